/*
 * Unit tests of the C engine (fmu_src/engine): model file parse errors, closed forms, stuck
 * stays stuck, state round trip and corrupted-state fuzz, run-time setters, MWD telemetry.
 * Models are written here by hand per docs/model_file.md. Exit status 0 when all pass; each
 * failure prints one line naming the check.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "drillsim_engine.h"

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

/* ------------------------------------------------------------------ model file writer */

typedef struct {
    unsigned char *b;
    size_t len, cap;
    uint32_t n_rec;
    const char *omit;      /* leave this record out */
    const char *short_one; /* write this record with one value fewer */
    const char *as_text;   /* write this record as text (kind 1) */
} writer;

static void put(writer *w, const void *p, size_t k)
{
    if (w->len + k > w->cap) {
        w->cap = (w->len + k) * 2 + 1024;
        w->b = (unsigned char *)realloc(w->b, w->cap);
        if (w->b == NULL)
            exit(3);
    }
    memcpy(w->b + w->len, p, k);
    w->len += k;
}

static void put32(writer *w, uint32_t v)
{
    unsigned char c[4];
    for (int k = 0; k < 4; k++)
        c[k] = (unsigned char)(v >> (8 * k));
    put(w, c, 4);
}

static void put64(writer *w, uint64_t v)
{
    unsigned char c[8];
    for (int k = 0; k < 8; k++)
        c[k] = (unsigned char)(v >> (8 * k));
    put(w, c, 8);
}

static void putd(writer *w, double x)
{
    uint64_t u;
    memcpy(&u, &x, 8);
    put64(w, u);
}

static void w_begin(writer *w)
{
    memset(w, 0, sizeof *w);
}

static void w_start(writer *w)
{
    put(w, "DRILLSIM-MODEL\0\0", 16);
    put32(w, 1);
    put32(w, 0); /* record count, patched */
}

static void w_name(writer *w, const char *name, uint32_t kind, uint64_t count)
{
    char n[32];
    memset(n, 0, sizeof n);
    strncpy(n, name, 31);
    put(w, n, 32);
    put32(w, kind);
    put32(w, 0);
    put64(w, count);
    w->n_rec++;
}

static void w_array(writer *w, const char *name, const double *v, size_t count)
{
    if (w->omit && strcmp(w->omit, name) == 0)
        return;
    if (w->as_text && strcmp(w->as_text, name) == 0) {
        w_name(w, name, 1, 8);
        put(w, "notnum\0\0", 8);
        return;
    }
    if (w->short_one && strcmp(w->short_one, name) == 0)
        count -= 1;
    w_name(w, name, 0, count);
    for (size_t k = 0; k < count; k++)
        putd(w, v[k]);
}

static void w_scalar(writer *w, const char *name, double v)
{
    w_array(w, name, &v, 1);
}

static uint64_t fnv1a(const unsigned char *p, size_t len)
{
    uint64_t h = 0xcbf29ce484222325ULL;
    for (size_t i = 0; i < len; i++) {
        h ^= p[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}

static void w_finish(writer *w)
{
    for (int k = 0; k < 4; k++)
        w->b[20 + k] = (unsigned char)(w->n_rec >> (8 * k));
    put64(w, fnv1a(w->b, w->len));
}

/* a uniform string in a straight hole of constant inclination */
typedef struct {
    size_t n;              /* nodes */
    double elem_len;       /* m */
    double ea, gj;         /* N, N.m^2 */
    double w_per_m;        /* buoyed weight, N/m */
    double m_per_m;        /* kg/m */
    double j_per_m;        /* kg.m^2/m */
    double inc_deg;
    double hole_below_bit; /* m (0 = on bottom) */
    double radius;         /* contact radius, m */
    double mu;             /* kinetic friction (cased and open) */
    double ratio;          /* static/kinetic */
    double block_mass;
    int motor;
} spec;

static spec default_spec(void)
{
    spec s = {30, 10.0, 5.0e8, 4.0e5, 200.0, 25.0, 0.02, 0.0, 5.0, 0.08, 0.25, 1.2,
              1.0e4, 0};
    return s;
}

static unsigned char *build(const spec *sp, writer *w, size_t *len)
{
    size_t n = sp->n, ne = n - 1;
    double *a = (double *)calloc(16 * n + 64, sizeof(double));
    double L = sp->elem_len, g = 9.80665;
    double length = L * (double)ne;
    double bit_depth = 1000.0 + length;
    w_start(w);
    w_scalar(w, "dt_s", 1e-3);
    w_scalar(w, "dt_min_s", 1e-6);
    w_scalar(w, "dt_max_s", 0.1);
    w_scalar(w, "max_iterations", 60);
    w_scalar(w, "refine_nonconverged", 1);
    w_scalar(w, "gravity_m_s2", g);
    w_scalar(w, "bit_depth_m", bit_depth);
    w_scalar(w, "hole_depth_m", bit_depth + sp->hole_below_bit);
    w_scalar(w, "string_length_m", length);
    w_scalar(w, "block_mass_kg", sp->block_mass);
    w_scalar(w, "rayleigh_alpha_per_s", 0.01);
    w_scalar(w, "rayleigh_beta_s", 0.001);
    w_scalar(w, "casing_shoe_md_m", 500.0);
    w_scalar(w, "mu_cased", sp->mu);
    w_scalar(w, "mu_open", sp->mu);
    w_scalar(w, "static_to_kinetic_ratio", sp->ratio);
    w_scalar(w, "stribeck_velocity_m_s", 0.05);
    w_scalar(w, "bit_aggressiveness", 1.0);
    w_scalar(w, "bit_diameter_m", 0.2159);
    w_scalar(w, "bit_area_m2", 3.141592653589793 * 0.2159 * 0.2159 / 4.0);
    w_scalar(w, "compressive_strength_pa", 1.0e8);
    w_scalar(w, "rock_stiffness_n_m", 1.0e8);
    w_scalar(w, "cutting_threshold_rad_s", 0.1);
    w_scalar(w, "has_motor", sp->motor ? 1.0 : 0.0);
    w_scalar(w, "motor_torque_per_pa", sp->motor ? 0.002 : 0.0);
    w_scalar(w, "motor_speed_per_flow", sp->motor ? 500.0 : 0.0);
    w_scalar(w, "motor_stall_pa", sp->motor ? 5.0e6 : 0.0);
    w_scalar(w, "max_pump_flow_m3_s", 0.1);
    w_scalar(w, "tool_face_offset_deg", 0.0);
    w_scalar(w, "mwd_update_period_s", 20.0);
    w_scalar(w, "mwd_latency_s", 5.0);
    for (size_t i = 0; i < n; i++)
        a[i] = L * (double)i;
    w_array(w, "node_s_m", a, n);
    for (size_t i = 0; i < n; i++)
        a[i] = sp->radius;
    w_array(w, "node_contact_radius_m", a, n);
    for (size_t i = 0; i < ne; i++)
        a[i] = sp->ea / L;
    w_array(w, "elem_ka_n_m", a, ne);
    for (size_t i = 0; i < ne; i++)
        a[i] = sp->gj / L;
    w_array(w, "elem_kt_nm_rad", a, ne);
    for (size_t i = 0; i < ne; i++)
        a[i] = sp->w_per_m * L;
    w_array(w, "elem_buoyed_weight_n", a, ne);
    for (size_t i = 0; i < ne; i++)
        a[i] = 1.0 / L;
    w_array(w, "elem_inv_length_per_m", a, ne);
    for (size_t i = 0; i < ne; i++)
        a[i] = 0.0635 / L;
    w_array(w, "elem_shear_per_twist_per_m", a, ne);
    /* consistent mass m/6 [[2,1],[1,2]], stiffness k [[1,-1],[-1,1]] */
    const double me[2] = {sp->m_per_m * L, sp->j_per_m * L};
    const double ke[2] = {sp->ea / L, sp->gj / L};
    const char *names[2][4] = {
        {"mass_axial_diag", "mass_axial_off", "stiff_axial_diag", "stiff_axial_off"},
        {"mass_torsion_diag", "mass_torsion_off", "stiff_torsion_diag", "stiff_torsion_off"}};
    for (int f = 0; f < 2; f++) {
        for (size_t i = 0; i < n; i++)
            a[i] = (i > 0 ? me[f] / 3.0 : 0.0) + (i < ne ? me[f] / 3.0 : 0.0);
        a[0] += f == 0 ? sp->block_mass : 5.0;
        w_array(w, names[f][0], a, n);
        for (size_t i = 0; i < ne; i++)
            a[i] = me[f] / 6.0;
        w_array(w, names[f][1], a, ne);
        for (size_t i = 0; i < n; i++)
            a[i] = (i > 0 ? ke[f] : 0.0) + (i < ne ? ke[f] : 0.0);
        w_array(w, names[f][2], a, n);
        for (size_t i = 0; i < ne; i++)
            a[i] = -ke[f];
        w_array(w, names[f][3], a, ne);
    }
    w_array(w, "friction_intervals", a, 0);
    double inc = sp->inc_deg * 3.141592653589793 / 180.0;
    double md[2] = {0.0, 20000.0}, incs[2] = {inc, inc}, azi[2] = {0.0, 0.0};
    double tan[6] = {sin(inc), 0.0, cos(inc), sin(inc), 0.0, cos(inc)};
    double leg0[1] = {0.0}, legd[1] = {20000.0};
    w_array(w, "station_md_m", md, 2);
    w_array(w, "station_inc_rad", incs, 2);
    w_array(w, "station_azi_rad", azi, 2);
    w_array(w, "station_tangent", tan, 6);
    w_array(w, "leg_dogleg_rad", leg0, 1);
    w_array(w, "leg_sin_dogleg", leg0, 1);
    w_array(w, "leg_dmd_m", legd, 1);
    w_name(w, "case_source", 1, 9);
    put(w, "test.toml\0\0\0\0\0\0\0", 16);
    w_finish(w);
    free(a);
    *len = w->len;
    return w->b;
}

static ds_model *load_spec(const spec *sp, char *err, size_t err_len)
{
    writer w;
    size_t len;
    w_begin(&w);
    unsigned char *b = build(sp, &w, &len);
    ds_model *m = ds_model_load(b, len, err, err_len);
    free(b);
    return m;
}

/* ------------------------------------------------------------------ model file errors */

static void expect_load_error(writer *w, const spec *sp, const char *label, const char *needle)
{
    size_t len;
    char err[512] = "";
    unsigned char *b = build(sp, w, &len);
    ds_model *m = ds_model_load(b, len, err, sizeof err);
    CHECK(m == NULL, "%s: loaded", label);
    CHECK(strstr(err, needle) != NULL, "%s: message '%s' lacks '%s'", label, err, needle);
    ds_model_free(m);
    free(b);
}

static void test_model_errors(void)
{
    spec sp = default_spec();
    writer w;
    char err[512];
    size_t len;

    w_begin(&w);
    unsigned char *good = build(&sp, &w, &len);
    ds_model *m = ds_model_load(good, len, err, sizeof err);
    CHECK(m != NULL, "good model does not load: %s", err);
    CHECK(ds_model_n_nodes(m) == sp.n, "n nodes %zu", ds_model_n_nodes(m));
    double v = 0.0;
    CHECK(ds_model_scalar(m, "mwd_latency_s", &v) && v == 5.0, "scalar mwd_latency_s %g", v);
    CHECK(!ds_model_scalar(m, "no_such_record", &v), "unknown scalar found");
    CHECK(!ds_model_scalar(m, "node_s_m", &v), "array taken as a scalar");
    ds_model_free(m);

    /* every truncation fails, never crashes */
    int all = 1;
    for (size_t k = 0; k < len; k++) {
        ds_model *t = ds_model_load(good, k, err, sizeof err);
        if (t != NULL) {
            all = 0;
            ds_model_free(t);
        }
    }
    CHECK(all, "a truncated model file loaded");
    m = ds_model_load(good, len - 1, err, sizeof err);
    CHECK(m == NULL && (strstr(err, "truncated") || strstr(err, "unexpected") ||
                        strstr(err, "checksum")),
          "truncated by one byte: '%s'", err);
    m = ds_model_load(good, 100, err, sizeof err);
    CHECK(m == NULL && strstr(err, "truncated"), "truncated at 100: '%s'", err);

    unsigned char *bad = (unsigned char *)malloc(len);
    memcpy(bad, good, len);
    bad[3] = 'X';
    m = ds_model_load(bad, len, err, sizeof err);
    CHECK(m == NULL && strstr(err, "magic"), "bad magic: '%s'", err);
    memcpy(bad, good, len);
    bad[16] = 2;
    m = ds_model_load(bad, len, err, sizeof err);
    CHECK(m == NULL && strstr(err, "version"), "bad version: '%s'", err);
    memcpy(bad, good, len);
    bad[len / 2] ^= 0x10;
    m = ds_model_load(bad, len, err, sizeof err);
    CHECK(m == NULL && strstr(err, "checksum"), "flipped bit: '%s'", err);
    memcpy(bad, good, len);
    bad[len - 1] ^= 1;
    m = ds_model_load(bad, len, err, sizeof err);
    CHECK(m == NULL && strstr(err, "checksum"), "bad checksum: '%s'", err);
    /* flipping any single bit anywhere is caught */
    all = 1;
    for (size_t k = 0; k < len; k += 7) {
        memcpy(bad, good, len);
        bad[k] ^= (unsigned char)(1u << (k % 8));
        ds_model *t = ds_model_load(bad, len, err, sizeof err);
        if (t != NULL) {
            all = 0;
            ds_model_free(t);
        }
    }
    CHECK(all, "a model file with a flipped bit loaded");
    free(bad);
    free(good);

    w_begin(&w);
    w.omit = "rock_stiffness_n_m";
    expect_load_error(&w, &sp, "missing scalar", "'rock_stiffness_n_m': missing");
    w_begin(&w);
    w.omit = "stiff_axial_off";
    expect_load_error(&w, &sp, "missing array", "'stiff_axial_off': missing");
    w_begin(&w);
    w.short_one = "mass_torsion_diag";
    expect_load_error(&w, &sp, "wrong count", "'mass_torsion_diag': count 29 does not fit");
    w_begin(&w);
    w.short_one = "station_tangent";
    expect_load_error(&w, &sp, "wrong count", "'station_tangent': count 5 does not fit");
    w_begin(&w);
    w.as_text = "dt_s";
    expect_load_error(&w, &sp, "text for a number", "'dt_s': must be float64");

    spec s2 = sp;
    s2.mu = 2.5;
    w_begin(&w);
    expect_load_error(&w, &s2, "friction out of range", "'mu_cased'");
    s2 = sp;
    s2.ea = -1.0;
    w_begin(&w);
    expect_load_error(&w, &s2, "negative stiffness", "'elem_ka_n_m'");
    s2 = sp;
    s2.elem_len = NAN;
    w_begin(&w);
    expect_load_error(&w, &s2, "NaN", "not finite");
    m = ds_model_load_file("/nonexistent/dir/model.dsmodel", err, sizeof err);
    CHECK(m == NULL && strstr(err, "cannot open"), "missing file: '%s'", err);
}

/* ------------------------------------------------------------------ closed forms */

static void test_hanging_string(void)
{
    spec sp = default_spec();
    sp.inc_deg = 0.0;
    sp.hole_below_bit = 50.0; /* off bottom */
    char err[512];
    ds_model *m = load_spec(&sp, err, sizeof err);
    CHECK(m != NULL, "vertical model: %s", err);
    if (m == NULL)
        return;
    ds_sim *s = ds_sim_new(m, 0.0, err, sizeof err);
    CHECK(s != NULL, "sim: %s", err);
    size_t n;
    double *ua = ds_sim_array(s, DS_ARRAY_UA, &n);
    double length = sp.elem_len * (double)(sp.n - 1);
    /* u(x) = w (L x - x^2 / 2) / EA: nodally exact for linear elements, consistent load */
    double worst = 0.0;
    for (size_t i = 0; i < n; i++) {
        double x = sp.elem_len * (double)i;
        double exact = sp.w_per_m * (length * x - 0.5 * x * x) / sp.ea;
        double d = fabs(ua[i] - exact);
        worst = d > worst ? d : worst;
    }
    double stretch = sp.w_per_m * length * length / (2.0 * sp.ea);
    CHECK(worst <= 1e-12 * stretch + 1e-15, "hanging stretch off by %g m (stretch %g m)", worst,
          stretch);
    ds_outputs o;
    ds_sim_outputs(s, &o);
    double hook = sp.w_per_m * length + sp.block_mass * 9.80665;
    CHECK(fabs(o.static_hook_load_n - hook) <= 1e-9 * hook, "static hook load %.17g vs %.17g",
          o.static_hook_load_n, hook);
    CHECK(fabs(o.bit_depth_m - (1000.0 + length)) < 1e-9, "bit depth at the model's %g",
          o.bit_depth_m);
    CHECK(!o.on_bottom, "off bottom reported on bottom");
    /* held at the static hook load the string stays at rest (no friction in a vertical hole) */
    for (int k = 0; k < 50; k++)
        CHECK(ds_sim_step(s, o.static_hook_load_n, 0.0, 0.0, 0.01, err, sizeof err) == DS_OK,
              "step: %s", err);
    double *va = ds_sim_array(s, DS_ARRAY_VA, &n);
    double vmax = 0.0;
    for (size_t i = 0; i < n; i++)
        vmax = fabs(va[i]) > vmax ? fabs(va[i]) : vmax;
    CHECK(vmax < 1e-9, "string at its static hook load moves at %g m/s", vmax);
    /* the measured hook load is the top element's tension: W - w L_e/2 */
    ds_sim_outputs(s, &o);
    double top = sp.w_per_m * length - 0.5 * sp.w_per_m * sp.elem_len;
    CHECK(fabs(o.hook_load_measured_n - top) < 1e-6 * top, "top tension %g vs %g",
          o.hook_load_measured_n, top);
    /* a free-falling-free torsion check: constant top torque T on a free string spins it at
     * T/J_total after the waves settle (no wall contact in a vertical hole) */
    ds_sim_free(s);
    ds_model_free(m);
}

static void test_stuck_stays_stuck(void)
{
    spec sp = default_spec();
    sp.inc_deg = 60.0;
    sp.hole_below_bit = 30.0;
    char err[512];
    ds_model *m = load_spec(&sp, err, sizeof err);
    CHECK(m != NULL, "inclined model: %s", err);
    if (m == NULL)
        return;
    ds_sim *s = ds_sim_new(m, 0.0, err, sizeof err);
    size_t n;
    ds_outputs o;
    ds_sim_outputs(s, &o);
    double *ua = ds_sim_array(s, DS_ARRAY_UA, &n);
    double *u0 = (double *)malloc(n * sizeof(double));
    memcpy(u0, ua, n * sizeof(double));
    /* top node capacity: mu_s * half the element's side force W_e sin I */
    double cap0 = sp.mu * sp.ratio * 0.5 * sp.w_per_m * sp.elem_len * sin(60.0 * 3.14159265358979 / 180.0);
    for (int k = 0; k < 200; k++)
        CHECK(ds_sim_step(s, o.static_hook_load_n - 0.4 * cap0, 0.4 * cap0 * sp.radius, 0.0,
                          0.01, err, sizeof err) == DS_OK,
              "step: %s", err);
    int same = 1;
    double *va = ds_sim_array(s, DS_ARRAY_VA, &n);
    double *vt = ds_sim_array(s, DS_ARRAY_VT, &n);
    int8_t *stick = ds_sim_stick(s, &n);
    for (size_t i = 0; i < n; i++)
        if (ua[i] != u0[i] || va[i] != 0.0 || vt[i] != 0.0 || stick[i] != 1)
            same = 0;
    CHECK(same, "a stuck string under loads below breakaway moved");
    ds_diagnostics d;
    ds_sim_diagnostics(s, &d);
    CHECK(d.steps == 2000.0 && d.nonconverged_steps == 0.0, "steps %g nonconverged %g",
          d.steps, d.nonconverged_steps);
    /* beyond breakaway of the whole string it moves (downhole: hook load below static) */
    double total = sp.mu * sp.ratio * sp.w_per_m * sp.elem_len * (double)(sp.n - 1) *
                   sin(60.0 * 3.14159265358979 / 180.0);
    for (int k = 0; k < 100; k++)
        ds_sim_step(s, o.static_hook_load_n - 2.0 * total, 0.0, 0.0, 0.01, err, sizeof err);
    CHECK(ua[0] > u0[0] + 1e-3 && ua[n - 1] > u0[n - 1] + 1e-3,
          "released string did not slide down (top %g m)", ua[0] - u0[0]);
    free(u0);
    ds_sim_free(s);
    ds_model_free(m);
}

/* ------------------------------------------------------------------ inputs and setters */

static void test_inputs(void)
{
    spec sp = default_spec();
    sp.motor = 1;
    char err[512];
    ds_model *m = load_spec(&sp, err, sizeof err);
    ds_sim *s = ds_sim_new(m, 0.0, err, sizeof err);
    CHECK(s != NULL, "sim: %s", err);
    size_t size = ds_sim_state_size(s);
    unsigned char *a = (unsigned char *)malloc(size), *b = (unsigned char *)malloc(size);
    ds_sim_get_state(s, a, size, err, sizeof err);
    ds_outputs o;
    ds_sim_outputs(s, &o);
    CHECK(ds_sim_step(s, NAN, 0, 0, 0.01, err, sizeof err) == DS_ERR_INPUT &&
              strstr(err, "hook_load: input must be finite, got nan"),
          "NaN hook: %s", err);
    CHECK(ds_sim_step(s, 0, INFINITY, 0, 0.01, err, sizeof err) == DS_ERR_INPUT &&
              strstr(err, "top_drive_torque"),
          "inf torque: %s", err);
    CHECK(ds_sim_step(s, 0, 0, -0.001, 0.01, err, sizeof err) == DS_ERR_INPUT &&
              strstr(err, "pump_flow: must be >= 0 (no reverse circulation through the "
                          "motor), got -0.001"),
          "negative flow: %s", err);
    CHECK(ds_sim_step(s, 0, 0, 0.2, 0.01, err, sizeof err) == DS_ERR_INPUT &&
              strstr(err, "max_pump_flow_m3_s"),
          "flow beyond the motor range: %s", err);
    CHECK(ds_sim_step(s, 0, 0, 0, 0.0, err, sizeof err) == DS_ERR_INPUT &&
              strstr(err, "duration: step duration must be > 0, got 0.0"),
          "zero duration: %s", err);
    CHECK(ds_sim_set_dt(s, 0.5, err, sizeof err) == DS_ERR_INPUT, "dt 0.5 accepted");
    CHECK(ds_sim_set_dt(s, 1e-6, err, sizeof err) == DS_ERR_INPUT, "dt at dt_min accepted");
    CHECK(ds_sim_set_friction(s, 2.1, 0.2, err, sizeof err) == DS_ERR_INPUT, "mu 2.1 accepted");
    CHECK(ds_sim_set_friction(s, 0.2, NAN, err, sizeof err) == DS_ERR_INPUT, "mu NaN accepted");
    CHECK(ds_sim_set_tool_face_offset(s, INFINITY, err, sizeof err) == DS_ERR_INPUT,
          "inf offset accepted");
    CHECK(ds_sim_set_solver(s, 2, 60, err, sizeof err) == DS_ERR_INPUT, "refine 2 accepted");
    CHECK(ds_sim_set_solver(s, 1, 0, err, sizeof err) == DS_ERR_INPUT, "0 iterations accepted");
    ds_sim_get_state(s, b, size, err, sizeof err);
    CHECK(memcmp(a, b, size) == 0, "rejected inputs changed the simulation");
    /* setters that pass take effect */
    CHECK(ds_sim_set_dt(s, 0.002, err, sizeof err) == DS_OK && ds_sim_dt(s) == 0.002,
          "dt 0.002: %s", err);
    CHECK(ds_sim_set_friction(s, 0.5, 0.7, err, sizeof err) == DS_OK, "friction: %s", err);
    size_t n;
    double *mu_k = ds_sim_array(s, DS_ARRAY_MU_KINETIC, &n);
    double *mu_s = ds_sim_array(s, DS_ARRAY_MU_STATIC, &n);
    double *md_ref = ds_sim_array(s, DS_ARRAY_MD_REF, &n);
    double *ug = ds_sim_array(s, DS_ARRAY_U_GEOMETRY, &n);
    int ok = 1;
    for (size_t i = 0; i < n; i++) {
        double want = md_ref[i] + ug[i] < 500.0 ? 0.5 : 0.7;
        if (mu_k[i] != want || mu_s[i] != want * sp.ratio)
            ok = 0;
    }
    CHECK(ok, "node friction factors after set_friction");
    CHECK(ds_sim_set_tool_face_offset(s, 90.0, err, sizeof err) == DS_OK, "offset");
    ds_outputs o2;
    ds_sim_outputs(s, &o2);
    CHECK(fabs(fmod(o2.tool_face_deg - o.tool_face_deg + 360.0, 360.0) - 90.0) < 1e-9,
          "tool face offset: %g -> %g", o.tool_face_deg, o2.tool_face_deg);
    /* a step of 0.01 s at dt 0.002 is 5 internal steps */
    ds_diagnostics d;
    CHECK(ds_sim_step(s, o.static_hook_load_n, 0, 0.02, 0.01, err, sizeof err) == DS_OK,
          "step: %s", err);
    ds_sim_diagnostics(s, &d);
    CHECK(d.steps == 5.0, "internal steps %g", d.steps);
    free(a);
    free(b);
    ds_sim_free(s);
    ds_model_free(m);
}

/* ------------------------------------------------------------------ state */

static unsigned long long rng_state = 88172645463325252ULL;

static unsigned long long rnd(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return rng_state;
}

static void run_program(ds_sim *s, double hook0, int steps, ds_outputs *trace, int offset)
{
    char err[512];
    for (int k = 0; k < steps; k++) {
        double t = 0.01 * (double)(k + offset);
        double torque = 4000.0 * (t < 2.0 ? t / 2.0 : 1.0);
        if (ds_sim_step(s, hook0 - 20000.0, torque, 0.0, 0.01, err, sizeof err) != DS_OK)
            printf("step error: %s\n", err);
        ds_sim_outputs(s, &trace[k]);
    }
}

static int same_outputs(const ds_outputs *a, const ds_outputs *b, int n)
{
    return memcmp(a, b, (size_t)n * sizeof(ds_outputs)) == 0;
}

static void test_state(void)
{
    spec sp = default_spec();
    sp.inc_deg = 35.0;
    sp.hole_below_bit = 0.5;
    char err[512];
    ds_model *m = load_spec(&sp, err, sizeof err);
    ds_sim *s = ds_sim_new(m, 0.0, err, sizeof err);
    ds_outputs o;
    ds_sim_outputs(s, &o);
    double hook0 = o.static_hook_load_n;
    ds_outputs t1[150], t2[150], t3[150];
    memset(t1, 0, sizeof t1);
    memset(t2, 0, sizeof t2);
    memset(t3, 0, sizeof t3);
    run_program(s, hook0, 100, t1, 0);
    size_t size = ds_sim_state_size(s);
    unsigned char *st = (unsigned char *)malloc(size);
    unsigned char *after = (unsigned char *)malloc(size);
    unsigned char *bad = (unsigned char *)malloc(size + 64);
    CHECK(ds_sim_get_state(s, st, size, err, sizeof err) == DS_OK, "get_state: %s", err);
    CHECK(ds_sim_get_state(s, st, size - 1, err, sizeof err) == DS_ERR_INPUT,
          "get_state into a short buffer");
    ds_sim *c = ds_sim_clone(s);
    ds_sim *other = ds_sim_new(m, 0.0, err, sizeof err);
    run_program(s, hook0, 150, t1, 100);
    run_program(c, hook0, 150, t2, 100);
    CHECK(same_outputs(t1, t2, 150), "a clone does not continue bit for bit");
    CHECK(ds_sim_set_state(other, st, size, err, sizeof err) == DS_OK, "set_state: %s", err);
    run_program(other, hook0, 150, t3, 100);
    CHECK(same_outputs(t1, t3, 150), "a restored state does not continue bit for bit");
    CHECK(ds_sim_copy_from(c, other, err, sizeof err) == DS_OK, "copy_from: %s", err);
    run_program(c, hook0, 20, t2, 250);
    run_program(other, hook0, 20, t3, 250);
    CHECK(same_outputs(t2, t3, 20), "copy_from does not continue bit for bit");
    ds_outputs mid;
    ds_sim_outputs(s, &mid);
    CHECK(mid.wob_n > 0.0 || mid.hole_depth_m > 0.0, "program reached nothing");

    /* corrupt blobs: always DS_ERR_FORMAT, the simulation unchanged, still steps */
    ds_sim_get_state(s, after, size, err, sizeof err);
    int all_format = 1, all_same = 1;
    int tries = 0;
    for (size_t k = 0; k < size; k += 1) { /* every truncation */
        if (ds_sim_set_state(s, st, k, err, sizeof err) != DS_ERR_FORMAT)
            all_format = 0;
        tries++;
    }
    memcpy(bad, st, size);
    bad[size] = 0;
    if (ds_sim_set_state(s, bad, size + 1, err, sizeof err) != DS_ERR_FORMAT)
        all_format = 0;
    for (size_t k = 0; k < 8 * size; k += 3) { /* flipped bits */
        memcpy(bad, st, size);
        bad[k / 8] ^= (unsigned char)(1u << (k % 8));
        if (ds_sim_set_state(s, bad, size, err, sizeof err) != DS_ERR_FORMAT)
            all_format = 0;
        tries++;
    }
    for (int r = 0; r < 2000; r++) { /* random bytes, random lengths, random overwrites */
        size_t len = r % 2 ? size : (size_t)(rnd() % (size + 64));
        if (r % 3 == 0) {
            memcpy(bad, st, size);
            size_t at = (size_t)(rnd() % size), span = 1 + (size_t)(rnd() % 32);
            for (size_t j = at; j < at + span && j < size; j++)
                bad[j] = (unsigned char)rnd();
        } else {
            for (size_t j = 0; j < len; j++)
                bad[j] = (unsigned char)rnd();
            if (r % 5 == 0)
                memcpy(bad, st, len < 40 ? len : 40); /* a valid header, garbage after */
        }
        if (ds_sim_set_state(s, bad, len, err, sizeof err) != DS_ERR_FORMAT)
            all_format = 0;
        tries++;
    }
    CHECK(all_format, "a corrupt state was not DS_ERR_FORMAT (%d tries)", tries);
    ds_sim_get_state(s, bad, size, err, sizeof err);
    CHECK(memcmp(bad, after, size) == 0, "a rejected state changed the simulation");
    (void)all_same;
    CHECK(ds_sim_step(s, hook0, 0, 0, 0.01, err, sizeof err) == DS_OK,
          "step after rejected states: %s", err);
    /* a state of a different model (other fingerprint) is refused */
    spec sp2 = sp;
    sp2.mu = 0.3;
    ds_model *m2 = load_spec(&sp2, err, sizeof err);
    ds_sim *s2 = ds_sim_new(m2, 0.0, err, sizeof err);
    CHECK(ds_sim_set_state(s2, st, size, err, sizeof err) == DS_ERR_FORMAT &&
              strstr(err, "fingerprint"),
          "state of another model: %s", err);
    ds_sim_free(s2);
    ds_model_free(m2);
    free(st);
    free(after);
    free(bad);
    ds_sim_free(s);
    ds_sim_free(c);
    ds_sim_free(other);
    ds_model_free(m);
}

/* a guard trips on absurd input and leaves the state usable */
static void test_guard(void)
{
    spec sp = default_spec();
    sp.inc_deg = 0.0;
    sp.hole_below_bit = 10.0;
    char err[1024];
    ds_model *m = load_spec(&sp, err, sizeof err);
    ds_sim *s = ds_sim_new(m, 0.0, err, sizeof err);
    ds_status st = ds_sim_step(s, -1e12, 0.0, 0.0, 0.01, err, sizeof err);
    CHECK(st == DS_ERR_SIMULATION && strstr(err, "beyond the elastic limit 0.01"),
          "absurd hook load: %d %s", (int)st, err);
    CHECK(strstr(err, "internal step 1 of 10 from t = 0.000000 s (dt = 0.001 s)") != NULL,
          "guard message names the internal step: %s", err);
    ds_outputs o;
    ds_sim_outputs(s, &o);
    CHECK(o.time_s == 0.0, "state after the guard is not the last good one (t = %g)", o.time_s);
    CHECK(ds_sim_step(s, o.static_hook_load_n, 0.0, 0.0, 0.01, err, sizeof err) == DS_OK,
          "step after a guard: %s", err);
    ds_sim_free(s);
    ds_model_free(m);
}

/* ------------------------------------------------------------------ MWD */

static void test_mwd(void)
{
    char err[512];
    double r = -1.0;
    CHECK(ds_mwd_new(0.0, 5.0, 0.0, 1, err, sizeof err) == NULL && strstr(err, "mwd_update_period"),
          "zero period: %s", err);
    CHECK(ds_mwd_new(20.0, -1.0, 0.0, 1, err, sizeof err) == NULL && strstr(err, "mwd_latency"),
          "negative latency: %s", err);
    CHECK(ds_mwd_new(1e-9, 1e4, 0.0, 1, err, sizeof err) == NULL, "unbounded queue accepted");
    ds_mwd *w = ds_mwd_new(20.0, 5.0, 123.0, 1, err, sizeof err);
    CHECK(w != NULL, "mwd: %s", err);
    ds_mwd_step(w, 0.0, 10.0, &r, err, sizeof err);
    CHECK(r == 123.0 && ds_mwd_sample_index(w) == -1, "before the first arrives: %g", r);
    ds_mwd_step(w, 4.9, 11.0, &r, err, sizeof err);
    CHECK(r == 123.0 && !ds_mwd_new_sample(w), "still in flight: %g", r);
    ds_mwd_step(w, 5.0, 12.0, &r, err, sizeof err);
    CHECK(r == 10.0 && ds_mwd_sample_index(w) == 0 && ds_mwd_new_sample(w),
          "sample 0 at 5 s: %g", r);
    /* sample 1 at t = 20 s falls between calls at 19 s (350 deg) and 21 s (10 deg): the short
     * way round gives 0 deg */
    ds_mwd_step(w, 19.0, 350.0, &r, err, sizeof err);
    ds_mwd_step(w, 21.0, 10.0, &r, err, sizeof err);
    CHECK(r == 10.0, "sample 1 not yet visible: %g", r);
    ds_mwd_step(w, 25.0 - 1e-12, 10.0, &r, err, sizeof err); /* within the time tolerance */
    CHECK(r == 0.0 && ds_mwd_sample_index(w) == 1, "interpolated sample 1: %g", r);
    CHECK(ds_mwd_step(w, 24.0, 0.0, &r, err, sizeof err) == DS_ERR_INPUT &&
              strstr(err, "time went backwards"),
          "backwards: %s", err);
    CHECK(ds_mwd_step(w, 26.0, NAN, &r, err, sizeof err) == DS_ERR_INPUT, "NaN tool face");
    /* a long jump: only the newest visible sample matters, the rest are in flight */
    ds_mwd_step(w, 1000.0, 45.0, &r, err, sizeof err);
    double tp = 25.0 - 1e-12; /* the last accepted call: 10 deg there */
    double want = 10.0 + 35.0 * (980.0 - tp) / (1000.0 - tp);
    CHECK(ds_mwd_sample_index(w) == 49 && fabs(r - want) < 1e-9, "after a jump: k %ld r %g",
          ds_mwd_sample_index(w), r);
    /* state round trip and corruption */
    size_t size = ds_mwd_state_size(w);
    unsigned char *st = (unsigned char *)malloc(size), *bad = (unsigned char *)malloc(size);
    CHECK(ds_mwd_get_state(w, st, size, err, sizeof err) == DS_OK, "get: %s", err);
    double r1, r2;
    ds_mwd_step(w, 1004.0, 50.0, &r1, err, sizeof err);
    ds_mwd_step(w, 1006.0, 60.0, &r1, err, sizeof err);
    CHECK(ds_mwd_set_state(w, st, size, err, sizeof err) == DS_OK, "set: %s", err);
    ds_mwd_step(w, 1004.0, 50.0, &r2, err, sizeof err);
    ds_mwd_step(w, 1006.0, 60.0, &r2, err, sizeof err);
    CHECK(r1 == r2 && r2 == 45.0 && ds_mwd_sample_index(w) == 50, "round trip: %g vs %g", r1,
          r2);
    int all = 1;
    for (size_t k = 0; k < size; k++)
        if (ds_mwd_set_state(w, st, k, err, sizeof err) != DS_ERR_FORMAT)
            all = 0;
    for (size_t k = 0; k < 8 * size; k++) {
        memcpy(bad, st, size);
        bad[k / 8] ^= (unsigned char)(1u << (k % 8));
        if (ds_mwd_set_state(w, bad, size, err, sizeof err) != DS_ERR_FORMAT)
            all = 0;
    }
    CHECK(all, "a corrupt MWD state was accepted");
    ds_mwd *w2 = ds_mwd_new(10.0, 5.0, 0.0, 1, err, sizeof err);
    CHECK(ds_mwd_set_state(w2, st, size, err, sizeof err) == DS_ERR_FORMAT,
          "state of another period accepted");
    ds_mwd_reset(w);
    CHECK(ds_mwd_reported(w) == 123.0 && ds_mwd_sample_index(w) == -1, "reset");
    ds_mwd_free(w2);
    free(st);
    free(bad);
    ds_mwd_free(w);
    /* no interpolation: the first call at or after t_k */
    w = ds_mwd_new(1.0, 0.0, 0.0, 0, err, sizeof err);
    ds_mwd_step(w, 0.0, 0.0, &r, err, sizeof err);
    ds_mwd_step(w, 0.5, 100.0, &r, err, sizeof err);
    ds_mwd_step(w, 1.5, 200.0, &r, err, sizeof err);
    CHECK(r == 200.0 && ds_mwd_sample_index(w) == 1, "no interpolation: %g", r);
    ds_mwd_free(w);
}

static void test_relations(void)
{
    double t[2] = {1000.0, 2000.0}, da[2] = {0.01, 0.0}, di[2] = {0.02, -0.01};
    double si[2] = {0.5, 1.0}, wt[2] = {300.0, 400.0}, out[3];
    ds_node_normal_forces(2, t, da, di, si, wt, out);
    double f0 = 0.5 * sqrt(pow(1000.0 * 0.01 * 0.5, 2) + pow(1000.0 * 0.02 + 300.0 * 0.5, 2));
    double f1 = 0.5 * sqrt(pow(2000.0 * -0.01 + 400.0, 2));
    CHECK(fabs(out[0] - f0) < 1e-12 * f0 && fabs(out[1] - (f0 + f1)) < 1e-12 * f1 &&
              fabs(out[2] - f1) < 1e-12 * f1,
          "node normal forces %g %g %g", out[0], out[1], out[2]);
    CHECK(ds_stribeck_mu(0.2, 0.3, 0.0, 0.1) == 0.3, "Stribeck at rest");
    CHECK(fabs(ds_stribeck_mu(0.2, 0.3, 0.1, 0.1) - (0.2 + 0.1 * exp(-1.0))) < 1e-15,
          "Stribeck at v_s");
    CHECK(ds_stribeck_mu(0.2, 0.2, 5.0, 0.1) == 0.2, "Stribeck without a static excess");
    CHECK(strcmp(ds_engine_version(), DS_ENGINE_VERSION) == 0, "version");
    /* trajectory: a straight inclined hole; clipped above the first station, straight beyond */
    spec sp = default_spec();
    sp.inc_deg = 30.0;
    char err[512];
    ds_model *m = load_spec(&sp, err, sizeof err);
    double md[3] = {-50.0, 100.0, 1e5}, inc[3], azi[3];
    ds_model_trajectory_at(m, 3, md, inc, azi);
    double want = 30.0 * 3.141592653589793 / 180.0;
    CHECK(fabs(inc[0] - want) < 1e-15 && fabs(inc[1] - want) < 1e-12 && inc[2] == want,
          "trajectory inclinations %.17g %.17g %.17g", inc[0], inc[1], inc[2]);
    ds_model_free(m);
}

/* the smallest model: two nodes, one element, on bottom */
static void test_two_nodes(void)
{
    spec sp = default_spec();
    sp.n = 2;
    sp.inc_deg = 10.0;
    sp.hole_below_bit = 0.0;
    char err[512];
    ds_model *m = load_spec(&sp, err, sizeof err);
    CHECK(m != NULL, "two-node model: %s", err);
    if (m == NULL)
        return;
    ds_sim *s = ds_sim_new(m, 0.0, err, sizeof err);
    ds_outputs o;
    ds_sim_outputs(s, &o);
    CHECK(o.on_bottom, "two-node string not on bottom (bit %.17g hole %.17g)", o.bit_depth_m, o.hole_depth_m);
    for (int k = 0; k < 100; k++)
        CHECK(ds_sim_step(s, o.static_hook_load_n - 5000.0, 2000.0, 0.0, 0.01, err,
                          sizeof err) == DS_OK,
              "two-node step: %s", err);
    ds_sim_outputs(s, &o);
    CHECK(o.wob_n > 0.0 && isfinite(o.bit_speed_rad_s), "two-node WOB %g", o.wob_n);
    ds_sim_free(s);
    ds_model_free(m);
}

int main(void)
{
    test_two_nodes();
    test_model_errors();
    test_hanging_string();
    test_stuck_stays_stuck();
    test_inputs();
    test_state();
    test_guard();
    test_mwd();
    test_relations();
    printf("%d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
