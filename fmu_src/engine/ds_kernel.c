/*
 * The Newmark time step with set-valued stick/slip friction (port of kernel.py, bit.py,
 * motor.py and torque_drag.py's force relations). The arithmetic is written in the same
 * order as the Python so that, compiled with -ffp-contract=off, results agree bit for bit.
 *
 * Newmark average acceleration (alpha = 1/4, delta = 1/2) per family, K_eff U+ = F_eff +
 * F_fric(U'+); Coulomb friction at each contact node in the plane (u', r_c theta') solved
 * implicitly with an active set (stick: velocity zero, reaction within mu_s F_N; slip: known
 * force mu(|v|) F_N along -v with a Newton tangent); the bit as a rock spring in series with
 * a cutting damper, a motor's reactive torque or a torsional Coulomb element; the hole cut
 * implicitly (Newton on the hole depth).
 */
#include "engine_internal.h"

#include <math.h>
#include <string.h>


void ds_newmark_coefficients(double dt, double alpha, double delta, double co[9])
{
    co[0] = 1.0 / (alpha * dt * dt);
    co[1] = delta / (alpha * dt);
    co[2] = 1.0 / (alpha * dt);
    co[3] = 1.0 / (2.0 * alpha) - 1.0;
    co[4] = delta / alpha - 1.0;
    co[5] = dt / 2.0 * (delta / alpha - 2.0);
    co[6] = dt * (1.0 - delta);
    co[7] = delta * dt;
    co[8] = dt;
}

void ds_factor_tridiagonal(size_t n, const double *diag, const double *off, double *inv_piv,
                           double *cp)
{
    inv_piv[0] = 1.0 / diag[0];
    for (size_t i = 1; i < n; i++) {
        cp[i - 1] = off[i - 1] * inv_piv[i - 1];
        inv_piv[i] = 1.0 / (diag[i] - off[i - 1] * cp[i - 1]);
    }
    cp[n - 1] = 0.0;
}

void ds_solve_factored(size_t n, const double *off, const double *inv_piv, const double *cp,
                       double last_pivot_inv, const double *rhs, double *x, double *dp)
{
    dp[0] = rhs[0] * inv_piv[0];
    for (size_t i = 1; i + 1 < n; i++)
        dp[i] = (rhs[i] - off[i - 1] * dp[i - 1]) * inv_piv[i];
    dp[n - 1] = (rhs[n - 1] - off[n - 2] * dp[n - 2]) * last_pivot_inv;
    x[n - 1] = dp[n - 1];
    for (size_t k = n - 1; k-- > 0;)
        x[k] = dp[k] - cp[k] * x[k + 1];
}

void ds_solve_masked(size_t n, const double *diag, const double *off, double extra_last,
                     const double *fixed, const double *rhs, double *x, double *cp, double *dp)
{
    for (size_t i = 0; i < n; i++) {
        double lo, d, up;
        if (fixed[i] != 0.0) {
            lo = 0.0;
            d = 1.0;
            up = 0.0;
        } else {
            lo = i > 0 ? off[i - 1] : 0.0;
            d = diag[i] + (i == n - 1 ? extra_last : 0.0);
            up = i < n - 1 ? off[i] : 0.0;
        }
        if (i == 0) {
            cp[0] = up / d;
            dp[0] = rhs[0] / d;
        } else {
            double m = d - lo * cp[i - 1];
            cp[i] = up / m;
            dp[i] = (rhs[i] - lo * dp[i - 1]) / m;
        }
    }
    x[n - 1] = dp[n - 1];
    for (size_t k = n - 1; k-- > 0;)
        x[k] = dp[k] - cp[k] * x[k + 1];
}

static double row_times(size_t n, const double *diag, const double *off, const double *x,
                        size_t i)
{
    double s = diag[i] * x[i];
    if (i > 0)
        s += off[i - 1] * x[i - 1];
    if (i < n - 1)
        s += off[i] * x[i + 1];
    return s;
}

void ds_effective_rhs(size_t n, const double *force, const double *md, const double *mo,
                      const double *cd, const double *co_, const double *u, const double *v,
                      const double *a, const double *co, double *out, double *pm, double *pc)
{
    const double a0 = co[0], a1 = co[1], a2 = co[2], a3 = co[3], a4 = co[4], a5 = co[5];
    for (size_t i = 0; i < n; i++) {
        pm[i] = a0 * u[i] + a2 * v[i] + a3 * a[i];
        pc[i] = a1 * u[i] + a4 * v[i] + a5 * a[i];
    }
    for (size_t i = 0; i < n; i++) {
        double s = force[i] + md[i] * pm[i] + cd[i] * pc[i];
        if (i > 0)
            s += mo[i - 1] * pm[i - 1] + co_[i - 1] * pc[i - 1];
        if (i < n - 1)
            s += mo[i] * pm[i + 1] + co_[i] * pc[i + 1];
        out[i] = s;
    }
}

/* Block-Thomas solve: per node the 2x2 block [[K_eff,a + t11, t12], [t12, K_eff,t + t22]],
 * diagonal off-blocks, the rows of fixed DOFs replaced by x = rhs. */
static void solve_blocks(size_t n, const double *ead, const double *eao, const double *etd,
                         const double *eto, double extra_last_a, const double *t11,
                         const double *t12, const double *t22, const double *fixa,
                         const double *fixt, const double *ba, const double *bt, double *xa,
                         double *xt, double *x11, double *x12, double *x21, double *x22,
                         double *y1, double *y2)
{
    double p11 = 0.0, p12 = 0.0, p21 = 0.0, p22 = 0.0, q1 = 0.0, q2 = 0.0;
    for (size_t i = 0; i < n; i++) {
        double la, a11, a12, ua_, lt, a21, a22, ut_;
        if (fixa[i] != 0.0) {
            la = 0.0;
            a11 = 1.0;
            a12 = 0.0;
            ua_ = 0.0;
        } else {
            la = i > 0 ? eao[i - 1] : 0.0;
            a11 = ead[i] + t11[i] + (i == n - 1 ? extra_last_a : 0.0);
            a12 = t12[i];
            ua_ = i < n - 1 ? eao[i] : 0.0;
        }
        if (fixt[i] != 0.0) {
            lt = 0.0;
            a21 = 0.0;
            a22 = 1.0;
            ut_ = 0.0;
        } else {
            lt = i > 0 ? eto[i - 1] : 0.0;
            a21 = t12[i];
            a22 = etd[i] + t22[i];
            ut_ = i < n - 1 ? eto[i] : 0.0;
        }
        double r1 = ba[i];
        double r2 = bt[i];
        if (fixa[i] != 0.0 && fixt[i] != 0.0) {
            p11 = p12 = p21 = p22 = 0.0;
            q1 = r1;
            q2 = r2;
            x11[i] = 0.0;
            x12[i] = 0.0;
            x21[i] = 0.0;
            x22[i] = 0.0;
            y1[i] = q1;
            y2[i] = q2;
            continue;
        }
        if (i > 0) {
            a11 -= la * p11;
            a12 -= la * p12;
            a21 -= lt * p21;
            a22 -= lt * p22;
            r1 -= la * q1;
            r2 -= lt * q2;
        }
        double det = a11 * a22 - a12 * a21;
        double i11 = a22 / det;
        double i12 = -a12 / det;
        double i21 = -a21 / det;
        double i22 = a11 / det;
        p11 = i11 * ua_;
        p12 = i12 * ut_;
        p21 = i21 * ua_;
        p22 = i22 * ut_;
        q1 = i11 * r1 + i12 * r2;
        q2 = i21 * r1 + i22 * r2;
        x11[i] = p11;
        x12[i] = p12;
        x21[i] = p21;
        x22[i] = p22;
        y1[i] = q1;
        y2[i] = q2;
    }
    xa[n - 1] = y1[n - 1];
    xt[n - 1] = y2[n - 1];
    for (size_t k = n - 1; k-- > 0;) {
        xa[k] = y1[k] - x11[k] * xa[k + 1] - x12[k] * xt[k + 1];
        xt[k] = y2[k] - x21[k] * xa[k + 1] - x22[k] * xt[k + 1];
    }
}

double ds_torque_on_bit(double aggressiveness, double wob_n, double bit_diameter_m)
{
    return aggressiveness * wob_n * bit_diameter_m / 3.0;
}

double ds_cutting_rate(double bit_speed_rad_s, double tob_nm, double bit_area_m2,
                       double compressive_strength_pa)
{
    return bit_speed_rad_s * tob_nm / (bit_area_m2 * compressive_strength_pa);
}

double ds_motor_speed(double no_load_speed_rad_s, double differential_pa, double stall_pa)
{
    double speed = no_load_speed_rad_s * (1.0 - differential_pa / stall_pa);
    return speed > 0.0 ? speed : 0.0;
}

void ds_bit_and_motor(double mu_b, double wob_n, double d_bit, int has_motor,
                      double torque_per_pa, double stall_pa, double no_load_rad_s,
                      double *tob, double *dp, double *speed)
{
    double t = ds_torque_on_bit(mu_b, wob_n, d_bit);
    if (!has_motor) {
        *tob = t;
        *dp = 0.0;
        *speed = 0.0;
        return;
    }
    double stall_torque = torque_per_pa * stall_pa;
    if (t > stall_torque)
        t = stall_torque;
    double d = t / torque_per_pa;
    *tob = t;
    *dp = d;
    *speed = ds_motor_speed(no_load_rad_s, d, stall_pa);
}

double ds_normal_force(double tension_n, double d_azi_rad, double d_inc_rad,
                       double sin_inc_mean, double buoyed_weight_n)
{
    double a = tension_n * d_azi_rad * sin_inc_mean;
    double b = tension_n * d_inc_rad + buoyed_weight_n * sin_inc_mean;
    return sqrt(a * a + b * b);
}

DS_API void ds_node_normal_forces(size_t n_elem, const double *tension_n, const double *d_azi,
                                  const double *d_inc, const double *sin_inc,
                                  const double *weight_n, double *out_node_n)
{
    for (size_t i = 0; i <= n_elem; i++)
        out_node_n[i] = 0.0;
    for (size_t e = 0; e < n_elem; e++) {
        double fn = 0.5 * ds_normal_force(tension_n[e], d_azi[e], d_inc[e], sin_inc[e],
                                          weight_n[e]);
        out_node_n[e] += fn;
        out_node_n[e + 1] += fn;
    }
}

DS_API double ds_stribeck_mu(double mu_kinetic, double mu_static, double speed_m_s,
                             double stribeck_velocity_m_s)
{
    if (mu_static == mu_kinetic)
        return mu_kinetic;
    double x = speed_m_s / stribeck_velocity_m_s;
    return mu_kinetic + (mu_static - mu_kinetic) * exp(-x * x);
}

static double copysign1(double x)
{
    return copysign(1.0, x);
}

int ds_advance(ds_sim *s, long long n_steps, const ds_factor *fac, double hook_n,
               double torque_nm, double motor_no_load_rad_s)
{
    const ds_model *m = s->model;
    const size_t n = s->n;
    const size_t last = n - 1;
    const double *co = fac->co;
    const double a0 = co[0], a1 = co[1], a2 = co[2], a3 = co[3], a4 = co[4], a5 = co[5];
    const double dt = co[8];
    const double *par = s->v.par;
    const double mu_b = par[P_MU_B], d_bit = par[P_D_BIT], a_bit = par[P_A_BIT];
    const double csf = par[P_CSF];
    const double k_rock = par[P_K_ROCK], threshold = par[P_THRESHOLD];
    const double md_ref_bit = par[P_MD_REF_BIT], v_s = par[P_VS];
    const int has_motor = par[P_HAS_MOTOR] > 0.5 && motor_no_load_rad_s > 0.0;
    const double torque_per_pa = par[P_TORQUE_PER_PA], stall_pa = par[P_STALL_PA];
    const long long max_iter = (long long)par[P_MAX_ITER];
    const double *ka = m->ka, *mad = m->mad, *mao = m->mao, *mtd = m->mtd, *mto = m->mto;
    const double *cad = s->cad, *cao = s->cao, *ctd = s->ctd, *cto = s->cto;
    const double *ead = fac->ead, *eao = fac->eao, *etd = fac->etd, *eto = fac->eto;
    const double *ea_ipiv = fac->ea_ipiv, *ea_cp = fac->ea_cp;
    const double *et_ipiv = fac->et_ipiv, *et_cp = fac->et_cp;
    const double *grav = s->grav, *d_azi = s->d_azi, *d_inc = s->d_inc;
    const double *sin_inc = s->sin_inc, *weight = m->weight;
    const double *mu_k = s->mu_k, *mu_s = s->mu_s, *radius = m->radius;
    double *ua = s->ua, *va = s->va, *aa = s->aa, *ut = s->ut, *vt = s->vt, *at = s->at;
    double *fda = s->fda, *fdt = s->fdt, *sc = s->v.sc;
    int8_t *stick = s->stick;
    const ds_work *w = &s->w;
    double *ra = w->ra, *rt = w->rt, *ba = w->ba, *bt = w->bt;
    double *una = w->una, *unt = w->unt, *vna = w->vna, *vnt = w->vnt;
    double *dp = w->dp, *tens = w->tens, *fn = w->fn, *cap = w->cap, *fk = w->fk;
    double *fra = w->fra, *frt = w->frt, *fixa = w->fixa, *fixt = w->fixt;
    double *t11 = w->t11, *t12 = w->t12, *t22 = w->t22;
    double *x11 = w->x11, *x12 = w->x12, *x21 = w->x21, *x22 = w->x22;
    double *y1 = w->y1, *y2 = w->y2;
    const double last_plain_inv = ea_ipiv[last];
    /* direction tolerance of the slip iteration; contact speeds below v_eps are round-off;
     * v_floor caps the Newton damping of a node just released */
    const double dir_tol = 1e-6;
    const double v_eps = 1e-8;
    const double v_floor = 1e-9;

    for (long long step = 0; step < n_steps; step++) {
        double hole = sc[S_HOLE];
        double wob = sc[S_WOB];
        /* normal forces and friction capacities from the tension at the start of the step */
        for (size_t e = 0; e + 1 < n; e++)
            tens[e] = ka[e] * (ua[e + 1] - ua[e]);
        ds_node_normal_forces(n - 1, tens, d_azi, d_inc, sin_inc, weight, fn);
        for (size_t i = 0; i < n; i++)
            cap[i] = mu_s[i] * fn[i];
        /* bit torque from the WOB at the start of the step */
        double tob_demand = ds_torque_on_bit(mu_b, wob, d_bit);
        double motor_torque = 0.0;
        double bit_cap = 0.0;
        double stall_torque = torque_per_pa * stall_pa;
        if (has_motor)
            motor_torque = tob_demand < stall_torque ? tob_demand : stall_torque;
        else
            bit_cap = tob_demand;
        /* effective right-hand sides (external loads, no friction yet) */
        for (size_t i = 0; i < n; i++) {
            ba[i] = grav[i];
            bt[i] = 0.0;
        }
        ba[0] -= hook_n;
        bt[0] += torque_nm;
        ds_effective_rhs(n, ba, mad, mao, cad, cao, ua, va, aa, co, ra, x11, x12);
        ds_effective_rhs(n, bt, mtd, mto, ctd, cto, ut, vt, at, co, rt, x11, x12);
        int contact = sc[S_CONTACT] > 0.5;
        int bit_stick = sc[S_BIT_STICK] > 0.5;
        if (bit_cap <= 0.0)
            bit_stick = 0;
        double bit_sign = sc[S_BIT_SIGN];
        /* slip nodes: kinetic force and Newton tangent from the velocity at the start */
        for (size_t i = 0; i < n; i++) {
            t11[i] = 0.0;
            t12[i] = 0.0;
            t22[i] = 0.0;
            if (cap[i] > 0.0 && stick[i] == 0) {
                double wa = va[i];
                double wt = radius[i] * vt[i];
                double speed = sqrt(wa * wa + wt * wt);
                fk[i] = ds_stribeck_mu(mu_k[i], mu_s[i], speed, v_s) * fn[i];
                if (speed > v_eps) {
                    fda[i] = -wa / speed;
                    fdt[i] = -wt / speed;
                }
                double c = fk[i] / (v_floor > speed ? v_floor : speed);
                double r = radius[i];
                t11[i] = a1 * c * (1.0 - fda[i] * fda[i]);
                t12[i] = -a1 * c * r * fda[i] * fdt[i];
                t22[i] = a1 * c * r * r * (1.0 - fdt[i] * fdt[i]);
            }
        }
        /* the rock under a cutting bit: k_rock in series with the cutting damper */
        double k_contact = k_rock;
        double beta_cut = 0.0;
        double omega0 = vt[last] + sc[S_MOTOR_SPEED];
        if (wob > 0.0 && omega0 > threshold) {
            beta_cut = ds_cutting_rate(omega0, ds_torque_on_bit(mu_b, wob, d_bit), a_bit, csf) /
                       wob;
            k_contact = k_rock / (1.0 + k_rock * dt * beta_cut);
        }
        int converged = 0;
        long long it = 0;
        while (it < max_iter) {
            it += 1;
            /* assemble the constrained, linearised system */
            int any_fix = 0;
            for (size_t i = 0; i < n; i++) {
                ba[i] = ra[i];
                bt[i] = rt[i];
                fixa[i] = 0.0;
                fixt[i] = 0.0;
                if (cap[i] > 0.0) {
                    any_fix = 1;
                    if (stick[i] != 0) {
                        fixa[i] = 1.0;
                        ba[i] = ua[i] + (a4 * va[i] + a5 * aa[i]) / a1;
                        if (radius[i] > 0.0) {
                            fixt[i] = 1.0;
                            bt[i] = ut[i] + (a4 * vt[i] + a5 * at[i]) / a1;
                        }
                    } else {
                        double pa = a1 * ua[i] + a4 * va[i] + a5 * aa[i];
                        double pt = a1 * ut[i] + a4 * vt[i] + a5 * at[i];
                        ba[i] += fk[i] * fda[i] + (t11[i] * pa + t12[i] * pt) / a1;
                        bt[i] += fk[i] * radius[i] * fdt[i] + (t12[i] * pa + t22[i] * pt) / a1;
                    }
                }
            }
            if (fixt[last] == 0.0)
                bt[last] -= motor_torque; /* the stator's reaction, from this iterate's WOB */
            if (bit_cap > 0.0) {
                any_fix = 1;
                if (bit_stick) {
                    if (fixt[last] == 0.0) {
                        fixt[last] = 1.0;
                        bt[last] = ut[last] + (a4 * vt[last] + a5 * at[last]) / a1;
                    }
                } else {
                    bt[last] += bit_cap * bit_sign;
                }
            }
            if (contact && fixa[last] == 0.0)
                ba[last] += k_contact * (hole - md_ref_bit);
            if (any_fix) {
                solve_blocks(n, ead, eao, etd, eto, contact ? k_contact : 0.0, t11, t12, t22,
                             fixa, fixt, ba, bt, una, unt, x11, x12, x21, x22, y1, y2);
            } else {
                double last_inv = last_plain_inv;
                if (contact)
                    last_inv = 1.0 / (ead[last] + k_contact - eao[last - 1] * ea_cp[last - 1]);
                ds_solve_factored(n, eao, ea_ipiv, ea_cp, last_inv, ba, una, dp);
                ds_solve_factored(n, eto, et_ipiv, et_cp, et_ipiv[last], bt, unt, dp);
            }
            for (size_t i = 0; i < n; i++) {
                vna[i] = a1 * (una[i] - ua[i]) - a4 * va[i] - a5 * aa[i];
                vnt[i] = a1 * (unt[i] - ut[i]) - a4 * vt[i] - a5 * at[i];
            }
            /* check the active set and the slip linearisation */
            int changed = 0;
            for (size_t i = 0; i < n; i++) {
                if (cap[i] <= 0.0) {
                    fra[i] = 0.0;
                    frt[i] = 0.0;
                    continue;
                }
                double r = radius[i];
                if (stick[i] != 0) {
                    double rxa = row_times(n, ead, eao, una, i) - ra[i];
                    double mag;
                    if (i == last && contact)
                        rxa += k_contact * una[i] - k_contact * (hole - md_ref_bit);
                    double rxt = 0.0;
                    if (r > 0.0) {
                        rxt = row_times(n, etd, eto, unt, i) - rt[i];
                        if (i == last)
                            rxt += motor_torque;
                        if (i == last && bit_cap > 0.0) {
                            if (!bit_stick) {
                                rxt -= bit_cap * bit_sign;
                            } else { /* the bit holds first, the wall takes the rest */
                                double held = fabs(rxt) <= bit_cap ? rxt : copysign(bit_cap, rxt);
                                rxt -= held;
                            }
                        }
                        double q = rxt / r;
                        mag = sqrt(rxa * rxa + q * q);
                    } else {
                        mag = fabs(rxa);
                    }
                    fra[i] = rxa;
                    frt[i] = rxt;
                    if (mag > cap[i] * (1.0 + 1e-12)) {
                        stick[i] = 0;
                        fda[i] = rxa / mag;
                        fdt[i] = r > 0.0 ? (rxt / r) / mag : 0.0;
                        fk[i] = mu_k[i] * fn[i];
                        double c = fk[i] / v_floor;
                        t11[i] = a1 * c * (1.0 - fda[i] * fda[i]);
                        t12[i] = -a1 * c * r * fda[i] * fdt[i];
                        t22[i] = a1 * c * r * r * (1.0 - fdt[i] * fdt[i]);
                        changed = 1;
                    }
                } else {
                    double wa = vna[i];
                    double wt = r * vnt[i];
                    double speed = sqrt(wa * wa + wt * wt);
                    fra[i] = fk[i] * fda[i];
                    frt[i] = fk[i] * r * fdt[i];
                    if (wa * fda[i] + wt * fdt[i] > v_eps) {
                        stick[i] = 1;
                        t11[i] = 0.0;
                        t12[i] = 0.0;
                        t22[i] = 0.0;
                        changed = 1;
                    } else if (speed > v_eps) {
                        double nda = -wa / speed;
                        double ndt = -wt / speed;
                        double fnew = ds_stribeck_mu(mu_k[i], mu_s[i], speed, v_s) * fn[i];
                        /* the velocity a1 (u+ - u) - ... carries the round-off of u: a
                         * direction is not asked to be finer than that */
                        double v_noise = 64.0 * 2.2e-16 * a1 *
                                         (fabs(una[i]) + fabs(ua[i]) +
                                          r * (fabs(unt[i]) + fabs(ut[i])));
                        double tol_i = v_noise / speed;
                        if (!(tol_i > dir_tol)) /* max(dir_tol, x) as Python: x only if larger */
                            tol_i = dir_tol;
                        if (fabs(nda - fda[i]) > tol_i || fabs(ndt - fdt[i]) > tol_i ||
                            fabs(fnew - fk[i]) > tol_i * (fk[i] + 1e-30)) {
                            fda[i] = nda;
                            fdt[i] = ndt;
                            fk[i] = fnew;
                            double c = fnew / (v_floor > speed ? v_floor : speed);
                            t11[i] = a1 * c * (1.0 - nda * nda);
                            t12[i] = -a1 * c * r * nda * ndt;
                            t22[i] = a1 * c * r * r * (1.0 - ndt * ndt);
                            changed = 1;
                        }
                    }
                }
            }
            if (bit_cap > 0.0) {
                if (bit_stick) {
                    if (!(cap[last] > 0.0 && stick[last] != 0 && radius[last] > 0.0)) {
                        double rb = row_times(n, etd, eto, unt, last) - rt[last];
                        if (cap[last] > 0.0 && stick[last] == 0) {
                            rb -= fk[last] * radius[last] * fdt[last];
                            rb += t12[last] * vna[last] / a1 + t22[last] * vnt[last] / a1;
                        }
                        if (fabs(rb) > bit_cap * (1.0 + 1e-12)) {
                            bit_stick = 0;
                            bit_sign = copysign1(rb);
                            changed = 1;
                        }
                    }
                } else {
                    double w_bit = vnt[last];
                    if (w_bit * bit_sign > v_eps) {
                        bit_stick = 1;
                        changed = 1;
                    } else if (fabs(w_bit) > v_eps && bit_sign != -copysign1(w_bit)) {
                        bit_sign = -copysign1(w_bit);
                        changed = 1;
                    }
                }
            }
            double penetration = md_ref_bit + una[last] - hole;
            double wob_it = contact && penetration > 0.0 ? k_contact * penetration : 0.0;
            double t_it = ds_torque_on_bit(mu_b, wob_it, d_bit);
            double n_it = 0.0;
            if (has_motor) {
                if (t_it > stall_torque)
                    t_it = stall_torque;
                n_it = ds_motor_speed(motor_no_load_rad_s, t_it / torque_per_pa, stall_pa);
                /* relative 1e-9, never below the round-off of the WOB */
                double wob_noise = 64.0 * 2.2e-16 * k_contact * (fabs(md_ref_bit) + fabs(hole));
                double tol_motor = 1e-9 * (1.0 + t_it) + wob_noise * mu_b * d_bit / 3.0;
                if (fabs(t_it - motor_torque) > tol_motor) {
                    motor_torque = t_it;
                    changed = 1;
                }
            }
            double omega_it = vnt[last] + n_it;
            double beta_it = 0.0;
            if (wob_it > 0.0 && omega_it > threshold)
                beta_it = ds_cutting_rate(omega_it, t_it, a_bit, csf) / wob_it;
            double wob_noise = 64.0 * 2.2e-16 * k_contact * (fabs(md_ref_bit) + fabs(hole));
            double tol_beta = (1e-9 + wob_noise / (1.0 > wob_it ? 1.0 : wob_it)) *
                              (beta_it + 1e-30);
            if (fabs(beta_it - beta_cut) > tol_beta) {
                beta_cut = beta_it;
                k_contact = k_rock / (1.0 + k_rock * dt * beta_cut);
                changed = 1;
            }
            if (contact && penetration < 0.0) {
                contact = 0;
                changed = 1;
            } else if (!contact && penetration > 0.0) {
                contact = 1;
                changed = 1;
            }
            if (!changed) {
                converged = 1;
                break;
            }
        }
        /* accept the step */
        for (size_t i = 0; i < n; i++) {
            double ana = a0 * (una[i] - ua[i]) - a2 * va[i] - a3 * aa[i];
            double ant = a0 * (unt[i] - ut[i]) - a2 * vt[i] - a3 * at[i];
            if (!(isfinite(una[i]) && isfinite(unt[i])))
                return 1;
            ua[i] = una[i];
            ut[i] = unt[i];
            if (fixa[i] != 0.0) {
                va[i] = 0.0;
                aa[i] = 0.0;
            } else {
                va[i] = vna[i];
                aa[i] = ana;
            }
            if (fixt[i] != 0.0) {
                vt[i] = 0.0;
                at[i] = 0.0;
            } else {
                vt[i] = vnt[i];
                at[i] = ant;
            }
        }
        /* bit, motor and cutting: cut with the state of this step, then carry the WOB, TOB,
         * dP and motor speed of the cut hole (the next step applies that torque) */
        double x_bit = md_ref_bit + ua[last];
        double wob_now = contact && x_bit > hole ? k_rock * (x_bit - hole) : 0.0;
        double tob_now, dp_now, n_motor;
        ds_bit_and_motor(mu_b, wob_now, d_bit, has_motor, torque_per_pa, stall_pa,
                         motor_no_load_rad_s, &tob_now, &dp_now, &n_motor);
        double bit_speed = vt[last] + n_motor;
        double rop = 0.0;
        if (wob_now > 0.0 && bit_speed > threshold) {
            /* implicit in H: H+ = H + dt w(H+) TOB(H+)/(A_b CSF), Newton on the hole depth */
            double new_hole = hole;
            for (int cut = 0; cut < 30; cut++) {
                double wob_c = k_rock * (x_bit - new_hole);
                if (wob_c <= 0.0)
                    break;
                double tob_c, dp_c, nm_c;
                ds_bit_and_motor(mu_b, wob_c, d_bit, has_motor, torque_per_pa, stall_pa,
                                 motor_no_load_rad_s, &tob_c, &dp_c, &nm_c);
                double omega_c = vt[last] + nm_c;
                if (omega_c <= threshold)
                    break;
                double rate = ds_cutting_rate(omega_c, tob_c, a_bit, csf);
                double dtob = mu_b * d_bit / 3.0;
                double domega = 0.0;
                if (has_motor) {
                    if (tob_c >= torque_per_pa * stall_pa)
                        dtob = 0.0;
                    else if (nm_c > 0.0)
                        domega = -motor_no_load_rad_s / (torque_per_pa * stall_pa) * dtob;
                }
                double drate = (omega_c * dtob + tob_c * domega) / (a_bit * csf);
                double slope = 1.0 + dt * k_rock * drate;
                if (slope < 0.1)
                    slope = 1.0;
                double residual = new_hole - hole - dt * rate;
                double step_h = residual / slope;
                new_hole -= step_h;
                if (fabs(step_h) < 1e-14 * (1.0 + fabs(new_hole)))
                    break;
            }
            if (new_hole > x_bit)
                new_hole = x_bit;
            if (new_hole > hole) {
                rop = (new_hole - hole) / dt;
                hole = new_hole;
            }
            wob_now = k_rock * (x_bit - hole);
            ds_bit_and_motor(mu_b, wob_now, d_bit, has_motor, torque_per_pa, stall_pa,
                             motor_no_load_rad_s, &tob_now, &dp_now, &n_motor);
            bit_speed = vt[last] + n_motor;
        }
        if (!has_motor && bit_cap > 0.0 && bit_stick) {
            double held = fabs(row_times(n, etd, eto, unt, last) - rt[last]);
            tob_now = held < tob_now ? held : tob_now; /* Python min(tob_now, held) */
        }
        sc[S_HOLE] = hole;
        sc[S_CONTACT] = contact ? 1.0 : 0.0;
        sc[S_BIT_STICK] = bit_stick ? 1.0 : 0.0;
        sc[S_BIT_SIGN] = bit_sign;
        sc[S_WOB] = wob_now;
        sc[S_TOB] = tob_now;
        sc[S_MOTOR_TORQUE] = motor_torque;
        sc[S_MOTOR_SPEED] = n_motor;
        sc[S_DP] = dp_now;
        sc[S_ROP] = rop;
        sc[S_BIT_SPEED] = bit_speed;
        s->v.total_iterations += (double)it;
        if ((double)it > sc[S_ITER_MAX])
            sc[S_ITER_MAX] = (double)it;
        if (!converged)
            sc[S_NONCONV] += 1.0;
        sc[S_TIME] += dt;
        sc[S_STEPS] += 1.0;
    }
    return 0;
}
