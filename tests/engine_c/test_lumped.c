/*
 * Unit tests of the lumped baseline in C (fmu_src/engine/lumped*.c): the lumped model file
 * (written here by hand per docs/model_file.md), the matrix exponential against closed forms,
 * the 4-DOF step against closed forms and invariants (static equilibrium, undamped twist
 * oscillation, steady viscous speed, the TOB law and the motor's power curve on bottom), the
 * ROP table rule, input checks, the state blob (round trip, every single-bit corruption and
 * truncation refused with the state unchanged), clone/copy and the run-time setters.
 * Exit status 0 when all pass; each failure prints one line naming the check.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "drillsim_lumped.h"

static int failures = 0;
static int checks = 0;

#define CHECK(cond, ...)                                                                     \
    do {                                                                                     \
        checks++;                                                                            \
        if (!(cond)) {                                                                       \
            failures++;                                                                      \
            printf("FAIL %s:%d: ", __FILE__, __LINE__);                                      \
            printf(__VA_ARGS__);                                                             \
            printf("\n");                                                                    \
        }                                                                                    \
    } while (0)

#define PI 3.141592653589793

/* ------------------------------------------------------------------ model file writer */

typedef struct {
    unsigned char *b;
    size_t len, cap;
    uint32_t n_rec;
} writer;

static void put(writer *w, const void *p, size_t k)
{
    if (w->len + k > w->cap) {
        w->cap = (w->len + k) * 2 + 1024;
        w->b = (unsigned char *)realloc(w->b, w->cap);
        if (w->b == NULL) exit(3);
    }
    memcpy(w->b + w->len, p, k);
    w->len += k;
}

static void put_u(writer *w, uint64_t v, int bytes)
{
    unsigned char c[8];
    for (int k = 0; k < bytes; k++) c[k] = (unsigned char)(v >> (8 * k));
    put(w, c, (size_t)bytes);
}

static void head(writer *w, const char *name, uint32_t kind, uint64_t count)
{
    char nm[32] = {0};
    strncpy(nm, name, 31);
    put(w, nm, 32);
    put_u(w, kind, 4);
    put_u(w, 0, 4);
    put_u(w, count, 8);
    w->n_rec++;
}

static void rec_values(writer *w, const char *name, const double *v, size_t n)
{
    head(w, name, 0, n);
    for (size_t i = 0; i < n; i++) {
        uint64_t bits;
        memcpy(&bits, &v[i], 8);
        put_u(w, bits, 8);
    }
}

static void rec_text(writer *w, const char *name, const char *text)
{
    size_t n = strlen(text);
    head(w, name, 1, n);
    put(w, text, n);
    static const unsigned char zeros[8] = {0};
    put(w, zeros, (8 - n % 8) % 8);
}

static uint64_t fnv(const unsigned char *p, size_t n)
{
    uint64_t h = 0xcbf29ce484222325ull;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ull;
    }
    return h;
}

/* A small lumped model. Scalars by name; `omit` leaves one record out, `bad`/`bad_value`
 * replaces one scalar's value. */
typedef struct {
    const char *omit;
    const char *bad;
    double bad_value;
    int motor;
    double hole_depth_m;
    double damping; /* c_r = c_b/4 = damping; c_ar, c_ab as given below */
} spec;

#define N_WOB 3
#define N_SPEED 4
static const double WOB_AXIS[N_WOB] = {0.0, 1e5, 2e5};
static const double SPEED_AXIS[N_SPEED] = {0.0, 1.0, 10.0, 30.0};

static double table_rop(int i, int j) { return 1e-8 * WOB_AXIS[i] * SPEED_AXIS[j] / 30.0; }

static unsigned char *model_bytes(const spec *s, size_t *len)
{
    writer w = {0};
    put(&w, "DRILLSIM-MODEL\0\0", 16);
    put_u(&w, 1, 4);
    put_u(&w, 0, 4); /* record count, patched below */
    struct {
        const char *name;
        double v;
    } sc[] = {
        {"top_inertia", 100.0},        {"top_damping", s->damping},
        {"bha_inertia", 50.0},         {"bha_damping", 4.0 * s->damping},
        {"torsional_stiffness", 1000.0}, {"top_mass", 2e4},
        {"top_axial_damping", 100.0},  {"bha_mass", 1e4},
        {"bha_axial_damping", 2000.0}, {"axial_stiffness", 2e6},
        {"top_weight", 3e5},           {"bha_weight", 1.5e5},
        {"tob_scale", 474.5},          {"rock_stiffness_n_m", 1e8},
        {"bit_depth_m", 1500.0},       {"hole_depth_m", s->hole_depth_m},
        {"block_mass_kg", 1.5e4},      {"top_drive_inertia_kgm2", 60.0},
        {"gravity_m_s2", 9.80665},     {"has_motor", s->motor ? 1.0 : 0.0},
        {"motor_torque_per_pa", 2e-3}, {"motor_speed_per_flow", 400.0},
        {"motor_stall_pa", 5e6},       {"tool_face_offset_deg", 30.0},
        {"dt_s", 1e-3},                {"dt_min_s", 1e-6},
        {"dt_max_s", 0.1},             {"mwd_update_period_s", 20.0},
        {"mwd_latency_s", 5.0},
    };
    if (s->omit == NULL || strcmp(s->omit, "model_kind") != 0)
        rec_text(&w, "model_kind", "lumped4");
    for (size_t i = 0; i < sizeof sc / sizeof sc[0]; i++) {
        if (s->omit != NULL && strcmp(s->omit, sc[i].name) == 0) continue;
        double v = s->bad != NULL && strcmp(s->bad, sc[i].name) == 0 ? s->bad_value : sc[i].v;
        rec_values(&w, sc[i].name, &v, 1);
    }
    double alpha[3] = {10.0, 2.0, 35.0};
    if (s->omit == NULL || strcmp(s->omit, "tob_alpha") != 0)
        rec_values(&w, "tob_alpha", alpha, 3);
    rec_values(&w, "rop_wob_n", WOB_AXIS, N_WOB);
    rec_values(&w, "rop_speed_rad_s", SPEED_AXIS, N_SPEED);
    double rop[N_WOB * N_SPEED];
    for (int i = 0; i < N_WOB; i++)
        for (int j = 0; j < N_SPEED; j++) rop[i * N_SPEED + j] = table_rop(i, j);
    rec_values(&w, "rop_m_s", rop, N_WOB * N_SPEED);
    rec_text(&w, "case_source", "test_lumped.c");
    rec_text(&w, "rop_table_source", "hand table");
    rec_text(&w, "some_future_record", "ignored"); /* unknown records are ignored */
    for (int k = 0; k < 4; k++) w.b[20 + k] = (unsigned char)(w.n_rec >> (8 * k));
    put_u(&w, fnv(w.b, w.len), 8);
    *len = w.len;
    return w.b;
}

static ds_lumped_model *load(const spec *s, char *err, size_t err_len)
{
    size_t len;
    unsigned char *b = model_bytes(s, &len);
    ds_lumped_model *m = ds_lumped_model_load(b, len, err, err_len);
    free(b);
    return m;
}

static const spec BASE = {NULL, NULL, 0.0, 1, 1500.0, 10.0};

/* ------------------------------------------------------------------ tests */

static void test_model_file(void)
{
    char err[256];
    ds_lumped_model *m = load(&BASE, err, sizeof err);
    CHECK(m != NULL, "base model loads: %s", err);
    if (m == NULL) return;
    ds_lumped_params p;
    ds_lumped_model_params(m, &p);
    CHECK(p.bha_inertia == 50.0 && p.has_motor == 1 && p.tob_alpha[2] == 35.0, "params read");
    double v = 0;
    CHECK(ds_lumped_model_scalar(m, "torsional_stiffness", &v) == 1 && v == 1000.0, "scalar");
    CHECK(ds_lumped_model_scalar(m, "nonsense", &v) == 0, "unknown scalar");
    CHECK(strcmp(ds_lumped_model_text(m, "case_source"), "test_lumped.c") == 0, "text");
    CHECK(ds_lumped_model_set_scalar(m, "bha_damping", 77.0, err, sizeof err) == DS_OK &&
              ds_lumped_model_scalar(m, "bha_damping", &v) && v == 77.0, "set_scalar");
    CHECK(ds_lumped_model_set_scalar(m, "bha_mass", -1.0, err, sizeof err) == DS_ERR_INPUT &&
              strstr(err, "bha_mass") && strstr(err, "> 0"), "set_scalar range: %s", err);
    CHECK(ds_lumped_model_set_scalar(m, "bit_depth_m", 1.0, err, sizeof err) == DS_ERR_INPUT,
          "structural scalar not settable");
    ds_lumped_model_free(m);

    /* missing and out-of-range records are named */
    const char *required[] = {"model_kind", "top_inertia", "tob_alpha", "dt_max_s",
                              "mwd_latency_s", "has_motor"};
    for (size_t i = 0; i < sizeof required / sizeof required[0]; i++) {
        spec s = BASE;
        s.omit = required[i];
        err[0] = 0;
        m = load(&s, err, sizeof err);
        CHECK(m == NULL && strstr(err, required[i]) != NULL, "missing %s: %s", required[i],
              err);
        ds_lumped_model_free(m);
    }
    struct {
        const char *name;
        double value;
        const char *rule;
    } bad[] = {{"bha_inertia", 0.0, "> 0"},       {"top_damping", -1.0, ">= 0"},
               {"top_weight", INFINITY, "finite"}, {"has_motor", 2.0, "0 or 1"},
               {"rock_stiffness_n_m", 0.0, "> 0"}, {"dt_s", 0.5, "dt_s"},
               {"motor_stall_pa", 0.0, "> 0"},     {"tob_scale", NAN, "finite"}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        spec s = BASE;
        s.bad = bad[i].name;
        s.bad_value = bad[i].value;
        err[0] = 0;
        m = load(&s, err, sizeof err);
        CHECK(m == NULL && strstr(err, bad[i].name) && strstr(err, bad[i].rule),
              "bad %s: %s", bad[i].name, err);
        ds_lumped_model_free(m);
    }
    /* without a motor its constants may be 0 */
    spec s = BASE;
    s.motor = 0;
    s.bad = "motor_stall_pa";
    s.bad_value = 0.0;
    m = load(&s, err, sizeof err);
    CHECK(m != NULL, "no motor, zero stall: %s", err);
    ds_lumped_model_free(m);

    /* every single-byte corruption and every truncation is refused */
    size_t len;
    unsigned char *b = model_bytes(&BASE, &len);
    int refused = 0;
    for (size_t i = 0; i < len; i++) {
        b[i] ^= 0x10;
        m = ds_lumped_model_load(b, len, err, sizeof err);
        refused += m == NULL;
        ds_lumped_model_free(m);
        b[i] ^= 0x10;
    }
    CHECK(refused == (int)len, "corrupt bytes refused: %d of %zu", refused, len);
    refused = 0;
    for (size_t cut = 0; cut < len; cut += 3) {
        m = ds_lumped_model_load(b, cut, err, sizeof err);
        refused += m == NULL;
        ds_lumped_model_free(m);
    }
    CHECK(refused == (int)((len + 2) / 3), "truncations refused");
    CHECK(ds_lumped_model_load(NULL, 0, err, sizeof err) == NULL, "NULL bytes");
    free(b);
}

static double max_abs_diff(const double *a, const double *b, size_t n)
{
    double d = 0;
    for (size_t i = 0; i < n; i++) d = fmax(d, fabs(a[i] - b[i]));
    return d;
}

static void test_expm(void)
{
    double out[64];
    /* diagonal: e^d */
    double d[9] = {-2.0, 0, 0, 0, 0.5, 0, 0, 0, 7.0};
    CHECK(ds_lumped_expm(3, d, out) == DS_OK, "expm diag");
    double want_d[9] = {exp(-2.0), 0, 0, 0, exp(0.5), 0, 0, 0, exp(7.0)};
    for (int i = 0; i < 9; i++)
        CHECK(fabs(out[i] - want_d[i]) <= 1e-14 * fabs(want_d[i]) + 1e-300, "diag %d", i);
    /* nilpotent: [[0, t], [0, 0]] -> [[1, t], [0, 1]] exactly-ish */
    double nil[4] = {0, 123.0, 0, 0}, want_n[4] = {1, 123.0, 0, 1};
    CHECK(ds_lumped_expm(2, nil, out) == DS_OK && max_abs_diff(out, want_n, 4) <= 1e-13,
          "nilpotent");
    /* rotations: every Pade degree and the scaling path */
    double angles[] = {1e-3, 0.1, 0.6, 1.5, 3.0, 50.0};
    for (size_t k = 0; k < sizeof angles / sizeof angles[0]; k++) {
        double w = angles[k];
        double r[4] = {0, -w, w, 0}, want[4] = {cos(w), -sin(w), sin(w), cos(w)};
        CHECK(ds_lumped_expm(2, r, out) == DS_OK && max_abs_diff(out, want, 4) <= 2e-15 * (1 + w),
              "rotation %g: %g", w, max_abs_diff(out, want, 4));
    }
    /* a damped oscillator's ZOH block: e^[[A, b], [0, 0]] gives the step response */
    double wn = 3.0, z = 0.2, t = 0.7;
    double aug[9] = {0, 1, 0, -wn * wn, -2 * z * wn, 1, 0, 0, 0};
    for (int i = 0; i < 9; i++) aug[i] *= t;
    CHECK(ds_lumped_expm(3, aug, out) == DS_OK, "zoh");
    double wd = wn * sqrt(1 - z * z);
    double x = (1 - exp(-z * wn * t) * (cos(wd * t) + z * wn / wd * sin(wd * t))) / (wn * wn);
    CHECK(fabs(out[2] - x) <= 1e-15, "step response %.17g vs %.17g", out[2], x);
    double bad[4] = {0, NAN, 0, 0};
    CHECK(ds_lumped_expm(2, bad, out) == DS_ERR_INPUT, "NaN refused");
    CHECK(ds_lumped_expm(9, bad, out) == DS_ERR_INPUT, "n > 8 refused");
    CHECK(ds_lumped_expm(0, bad, out) == DS_ERR_INPUT, "n = 0 refused");
}

static ds_lumped *make(const spec *s)
{
    char err[256];
    ds_lumped_model *m = load(s, err, sizeof err);
    if (m == NULL) {
        printf("FAIL cannot load: %s\n", err);
        exit(2);
    }
    ds_lumped *sim = ds_lumped_new(m, 0.0, err, sizeof err);
    ds_lumped_model_free(m); /* the simulation keeps its own copy */
    if (sim == NULL) {
        printf("FAIL cannot make: %s\n", err);
        exit(2);
    }
    return sim;
}

static void test_static_and_free_motion(void)
{
    spec s = BASE;
    s.hole_depth_m = 1600.0; /* off bottom */
    ds_lumped *sim = make(&s);
    ds_outputs o;
    ds_lumped_outputs(sim, &o);
    CHECK(o.static_hook_load_n == 4.5e5 && !o.on_bottom && o.bit_depth_m == 1500.0,
          "initial outputs");
    /* at rest in equilibrium: nothing moves; the hook sensor reads F_hook - m_block g */
    CHECK(ds_lumped_step(sim, o.static_hook_load_n, 0.0, 0.0, 5.0, NULL, 0) == DS_OK, "rest");
    ds_lumped_outputs(sim, &o);
    CHECK(fabs(o.block_velocity_m_s) < 1e-12 && fabs(o.block_position_m) < 1e-12 &&
              o.top_drive_speed_rad_s == 0.0 && fabs(o.time_s - 5.0) < 1e-15, "stays at rest");
    CHECK(fabs(o.hook_load_measured_n - (4.5e5 - 1.5e4 * 9.80665)) < 1e-6, "hook sensor %.17g",
          o.hook_load_measured_n);
    ds_lumped_free(sim);

    /* undamped twist: theta_r - theta_b = x0 cos(w t), w^2 = k (1/J_r + 1/J_b) */
    s.damping = 0.0;
    sim = make(&s);
    ds_lumped_state st;
    ds_lumped_get_values(sim, &st);
    st.xt[0] = 0.02;
    st.xt[1] = -0.01;
    CHECK(ds_lumped_set_values(sim, &st, NULL, 0) == DS_OK, "set values");
    double w = sqrt(1000.0 * (1.0 / 100.0 + 1.0 / 50.0));
    CHECK(ds_lumped_step(sim, 4.5e5, 0.0, 0.0, 10.0, NULL, 0) == DS_OK, "free twist");
    ds_lumped_get_values(sim, &st);
    double twist = st.xt[0] - st.xt[1];
    CHECK(fabs(twist - 0.03 * cos(w * 10.0)) < 1e-12, "twist %.17g vs %.17g", twist,
          0.03 * cos(w * 10.0));
    /* angular momentum is conserved without damping or bit: J_r w_r + J_b w_b = 0 */
    CHECK(fabs(100.0 * st.xt[2] + 50.0 * st.xt[3]) < 1e-12, "momentum");
    ds_lumped_free(sim);

    /* constant torque, viscous losses: steady speed T/(c_r + c_b), twist c_b w/k */
    s.damping = 10.0;
    sim = make(&s);
    CHECK(ds_lumped_step(sim, 4.5e5, 1000.0, 0.0, 200.0, NULL, 0) == DS_OK, "spin up");
    ds_lumped_get_values(sim, &st);
    double omega = 1000.0 / 50.0;
    CHECK(fabs(st.xt[2] - omega) < 1e-9 * omega && fabs(st.xt[3] - omega) < 1e-9 * omega,
          "steady speed %.17g %.17g", st.xt[2], st.xt[3]);
    CHECK(fabs((st.xt[0] - st.xt[1]) - 40.0 * omega / 1000.0) < 1e-9, "steady twist");
    ds_lumped_outputs(sim, &o);
    /* the torque sub reads T - J_td a - c_r w: at steady state T - c_r w */
    CHECK(fabs(o.surface_torque_nm - (1000.0 - 10.0 * omega)) < 1e-6, "surface torque %.17g",
          o.surface_torque_nm);
    ds_lumped_free(sim);
}

static double tob_law(double w)
{
    const double alpha[3] = {10.0, 2.0, 35.0};
    return ds_lumped_tob(w, 474.5, alpha);
}

static void test_on_bottom(void)
{
    ds_lumped *sim = make(&BASE); /* on bottom, motor */
    ds_outputs o;
    ds_lumped_outputs(sim, &o);
    CHECK(o.on_bottom && o.wob_n == 0.0, "starts on bottom with WOB 0");
    double hook = o.static_hook_load_n - 5e4, flow = 0.02, hole0 = o.hole_depth_m;
    double no_load = 400.0 * flow, stall_torque = 2e-3 * 5e6;
    for (int k = 0; k < 300; k++) {
        CHECK(ds_lumped_step(sim, hook, 3000.0, flow, 0.01, NULL, 0) == DS_OK, "drill %d", k);
        ds_lumped_outputs(sim, &o);
        if (k < 50 || o.wob_n <= 0) continue;
        /* TOB is the law at the bit speed (implicit solve) */
        CHECK(fabs(o.tob_nm - tob_law(o.bit_speed_rad_s)) <= 1e-9 * 474.5, "TOB law %d", k);
        /* the motor on its power curve, dp = TOB / (torque per Pa) */
        CHECK(fabs(o.motor_differential_pa - fmax(o.tob_nm, 0.0) / 2e-3) <= 1e-6, "dp %d", k);
        CHECK(fabs(o.motor_speed_rad_s - no_load * fmax(0.0, 1.0 - o.tob_nm / stall_torque)) <=
                  1e-12, "motor speed %d", k);
        CHECK(o.motor_torque_nm == o.tob_nm, "motor torque %d", k);
        /* the contact spring: WOB = k_rock (bit depth - hole), the hole only deepens */
        CHECK(o.hole_depth_m >= hole0 &&
                  fabs(o.wob_n - 1e8 * (o.bit_depth_m - o.hole_depth_m)) < 1e-3, "hole %d", k);
        CHECK(o.rop_m_s >= 0 && o.rop_m_s <= table_rop(2, 3), "rop %d", k);
    }
    ds_lumped_outputs(sim, &o);
    CHECK(o.wob_n > 1e4 && o.wob_n < 6e4 && o.hole_depth_m > hole0, "drilled: WOB %.6g",
          o.wob_n);
    /* ROP table: grid values exact, bilinear between, clipped outside */
    CHECK(ds_lumped_rop(sim, 1e5, 10.0) == table_rop(1, 2), "grid point");
    double mid = ds_lumped_rop(sim, 1.5e5, 20.0);
    double corners = 0.25 * (table_rop(1, 2) + table_rop(1, 3) + table_rop(2, 2) +
                             table_rop(2, 3));
    CHECK(fabs(mid - corners) < 1e-22, "bilinear centre");
    CHECK(ds_lumped_rop(sim, 1e9, 1e9) == table_rop(2, 3) && ds_lumped_rop(sim, -5, -5) == 0,
          "clipped");
    ds_lumped_free(sim);
}

static void test_inputs_and_setters(void)
{
    ds_lumped *sim = make(&BASE);
    char err[256];
    unsigned char a[512], b[512];
    size_t n = ds_lumped_state_size(sim);
    CHECK(n <= sizeof a, "state size %zu", n);
    ds_lumped_get_state(sim, a, n, NULL, 0);
    double bad_inputs[][4] = {{NAN, 0, 0, 0.01}, {0, INFINITY, 0, 0.01}, {0, 0, -1e-6, 0.01},
                              {0, 0, 0, 0.0},    {0, 0, 0, -1.0},       {0, 0, NAN, 0.01},
                              {0, 0, 0, INFINITY}};
    for (size_t i = 0; i < sizeof bad_inputs / sizeof bad_inputs[0]; i++) {
        double *x = bad_inputs[i];
        err[0] = 0;
        CHECK(ds_lumped_step(sim, x[0], x[1], x[2], x[3], err, sizeof err) == DS_ERR_INPUT &&
                  err[0] != 0, "bad input %zu", i);
    }
    ds_lumped_get_state(sim, b, n, NULL, 0);
    CHECK(memcmp(a, b, n) == 0, "bad inputs change nothing");
    /* internal step: (dt_min, dt_max]; offset: finite */
    CHECK(ds_lumped_set_dt(sim, 0.2, err, sizeof err) == DS_ERR_INPUT, "dt above range");
    CHECK(ds_lumped_set_dt(sim, 1e-6, err, sizeof err) == DS_ERR_INPUT, "dt_min exclusive");
    CHECK(ds_lumped_set_dt(sim, 0.1, err, sizeof err) == DS_OK && ds_lumped_dt(sim) == 0.1,
          "dt_max inclusive");
    ds_outputs o;
    ds_lumped_outputs(sim, &o);
    CHECK(fabs(o.tool_face_deg - 30.0) < 1e-12, "offset from the model");
    CHECK(ds_lumped_set_tool_face_offset(sim, NAN, err, sizeof err) == DS_ERR_INPUT, "offset");
    CHECK(ds_lumped_set_tool_face_offset(sim, -45.0, err, sizeof err) == DS_OK, "offset set");
    ds_lumped_outputs(sim, &o);
    CHECK(fabs(o.tool_face_deg - 315.0) < 1e-12, "offset wraps: %.17g", o.tool_face_deg);
    /* an overflowing state: DS_ERR_SIMULATION and the state of before the call */
    ds_lumped_get_state(sim, a, n, NULL, 0);
    CHECK(ds_lumped_step(sim, 4.5e5, 1.7e308, 0.0, 200.0, err, sizeof err) == DS_ERR_SIMULATION
              && strstr(err, "non-finite"), "overflow: %s", err);
    ds_lumped_get_state(sim, b, n, NULL, 0);
    CHECK(memcmp(a, b, n) == 0, "overflow restores the state");
    ds_lumped_free(sim);
}

static void test_state(void)
{
    ds_lumped *sim = make(&BASE);
    char err[256];
    for (int k = 0; k < 100; k++) ds_lumped_step(sim, 4e5, 3000.0, 0.02, 0.01, NULL, 0);
    size_t n = ds_lumped_state_size(sim);
    unsigned char *blob = malloc(n), *now = malloc(n), *again = malloc(n);
    CHECK(ds_lumped_get_state(sim, blob, n - 1, err, sizeof err) == DS_ERR_INPUT, "small buf");
    CHECK(ds_lumped_get_state(sim, blob, n, err, sizeof err) == DS_OK, "get state");
    ds_lumped *copy = ds_lumped_clone(sim);
    CHECK(copy != NULL, "clone");
    for (int k = 0; k < 50; k++) ds_lumped_step(sim, 4e5, 3000.0, 0.02, 0.0105, NULL, 0);
    ds_outputs o1, o2;
    ds_lumped_outputs(sim, &o1);
    ds_lumped_get_state(sim, now, n, NULL, 0);
    /* every single-bit flip and every truncation: DS_ERR_FORMAT, state unchanged */
    int refused = 0, total = 0;
    for (size_t i = 0; i < n; i++) {
        for (int bit = 0; bit < 8; bit++) {
            blob[i] ^= (unsigned char)(1u << bit);
            total++;
            refused += ds_lumped_set_state(sim, blob, n, err, sizeof err) == DS_ERR_FORMAT;
            blob[i] ^= (unsigned char)(1u << bit);
        }
    }
    CHECK(refused == total, "bit flips refused: %d of %d", refused, total);
    for (size_t cut = 0; cut < n; cut++)
        CHECK(ds_lumped_set_state(sim, blob, cut, err, sizeof err) == DS_ERR_FORMAT, "cut %zu",
              cut);
    ds_lumped_get_state(sim, again, n, NULL, 0);
    CHECK(memcmp(now, again, n) == 0, "refused blobs change nothing");
    /* restore and repeat: bit for bit, as the clone does */
    CHECK(ds_lumped_set_state(sim, blob, n, err, sizeof err) == DS_OK, "set state: %s", err);
    for (int k = 0; k < 50; k++) {
        ds_lumped_step(sim, 4e5, 3000.0, 0.02, 0.0105, NULL, 0);
        ds_lumped_step(copy, 4e5, 3000.0, 0.02, 0.0105, NULL, 0);
    }
    ds_lumped_outputs(sim, &o2);
    CHECK(memcmp(&o1, &o2, sizeof o1) == 0, "restored run repeats");
    ds_lumped_outputs(copy, &o2);
    CHECK(memcmp(&o1, &o2, sizeof o1) == 0, "clone repeats");
    /* copy_from: same model only */
    CHECK(ds_lumped_set_state(copy, blob, n, NULL, 0) == DS_OK &&
              ds_lumped_copy_from(sim, copy, err, sizeof err) == DS_OK, "copy_from");
    ds_lumped_get_state(sim, again, n, NULL, 0);
    CHECK(memcmp(blob, again, n) == 0, "copy_from copies");
    spec other = BASE;
    other.damping = 11.0;
    ds_lumped *foreign = make(&other);
    CHECK(ds_lumped_copy_from(foreign, sim, err, sizeof err) == DS_ERR_INPUT, "foreign copy");
    CHECK(ds_lumped_set_state(foreign, blob, n, err, sizeof err) == DS_ERR_FORMAT &&
              strstr(err, "another model"), "foreign blob: %s", err);
    /* set_values validates */
    ds_lumped_state st;
    ds_lumped_get_values(sim, &st);
    st.wob_n = -1.0;
    CHECK(ds_lumped_set_values(sim, &st, err, sizeof err) == DS_ERR_INPUT && strstr(err, "wob"),
          "negative WOB refused");
    st.wob_n = 0.0;
    st.xa[2] = NAN;
    CHECK(ds_lumped_set_values(sim, &st, err, sizeof err) == DS_ERR_INPUT, "NaN refused");
    ds_lumped_get_state(sim, again, n, NULL, 0);
    CHECK(memcmp(blob, again, n) == 0, "refused values change nothing");
    ds_lumped_free(foreign);
    ds_lumped_free(copy);
    ds_lumped_free(sim);
    free(blob);
    free(now);
    free(again);
}

int main(void)
{
    test_model_file();
    test_expm();
    test_static_and_free_motion();
    test_on_bottom();
    test_inputs_and_setters();
    test_state();
    printf("%d checks, %d failures\n", checks, failures);
    return failures == 0 ? 0 : 1;
}
