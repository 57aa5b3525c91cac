/*
 * The yardstick of the engine-cost benchmark: a plain Newmark step (average acceleration) of
 * the same tridiagonal axial and torsional families, with friction taken explicitly from the
 * velocity at the start of the step (no active set, no iteration, no guards). It is what a
 * step costs at the least on this mesh; bench/engine_cost.py reports the engine beside it.
 * Not part of the engine: never used for results.
 */
#include <math.h>
#include <stddef.h>

#if defined(_WIN32)
#define PLAIN_API __declspec(dllexport)
#else
#define PLAIN_API __attribute__((visibility("default")))
#endif

/* Thomas factors of a symmetric tridiagonal matrix: inverse pivots and c'. */
static void factor(size_t n, const double *d, const double *o, double *ipiv, double *cp) {
    ipiv[0] = 1.0 / d[0];
    for (size_t i = 1; i < n; i++) {
        cp[i - 1] = o[i - 1] * ipiv[i - 1];
        ipiv[i] = 1.0 / (d[i] - o[i - 1] * cp[i - 1]);
    }
    cp[n - 1] = 0.0;
}

static void solve(size_t n, const double *o, const double *ipiv, const double *cp,
                  const double *rhs, double *x, double *dp) {
    dp[0] = rhs[0] * ipiv[0];
    for (size_t i = 1; i < n; i++) dp[i] = (rhs[i] - o[i - 1] * dp[i - 1]) * ipiv[i];
    x[n - 1] = dp[n - 1];
    for (size_t i = n - 1; i-- > 0;) x[i] = dp[i] - cp[i] * x[i + 1];
}

/* F + M(a0 u + a2 v + a3 a) + C(a1 u + a4 v + a5 a), tridiagonal M and C. */
static void rhs_eff(size_t n, const double *f, const double *md, const double *mo,
                    const double *cd, const double *co, const double *u, const double *v,
                    const double *a, const double *k, double *pm, double *pc, double *out) {
    for (size_t i = 0; i < n; i++) {
        pm[i] = k[0] * u[i] + k[2] * v[i] + k[3] * a[i];
        pc[i] = k[1] * u[i] + k[4] * v[i] + k[5] * a[i];
    }
    for (size_t i = 0; i < n; i++) {
        double s = f[i] + md[i] * pm[i] + cd[i] * pc[i];
        if (i > 0) s += mo[i - 1] * pm[i - 1] + co[i - 1] * pc[i - 1];
        if (i + 1 < n) s += mo[i] * pm[i + 1] + co[i] * pc[i + 1];
        out[i] = s;
    }
}

/*
 * Advance n_steps with constant hook load and top-drive torque. Arrays of length n: the
 * families' M, C, K_eff diagonals (off-diagonals n-1), gravity, friction capacity mu*F_N [N],
 * contact radius [m]; state u, v, a per family; work (16 n doubles). Returns 0.
 */
PLAIN_API int plain_newmark(size_t n, size_t n_steps, double dt, double hook_n,
                            double torque_nm, const double *mad, const double *mao,
                            const double *cad, const double *cao, const double *kad,
                            const double *kao, const double *mtd, const double *mto,
                            const double *ctd, const double *cto, const double *ktd,
                            const double *kto, const double *grav, const double *cap,
                            const double *radius, double *ua, double *va, double *aa,
                            double *ut, double *vt, double *at, double *work) {
    const double alpha = 0.25, delta = 0.5;
    double k[6] = {1.0 / (alpha * dt * dt), delta / (alpha * dt), 1.0 / (alpha * dt),
                   1.0 / (2.0 * alpha) - 1.0, delta / alpha - 1.0,
                   dt / 2.0 * (delta / alpha - 2.0)};
    double *ead = work, *eao = work + n, *etd = work + 2 * n, *eto = work + 3 * n;
    double *ipa = work + 4 * n, *cpa = work + 5 * n, *ipt = work + 6 * n, *cpt = work + 7 * n;
    double *fa = work + 8 * n, *ft = work + 9 * n, *ra = work + 10 * n, *rt = work + 11 * n;
    double *pm = work + 12 * n, *pc = work + 13 * n, *dp = work + 14 * n, *un = work + 15 * n;
    if (n < 2) return 1;
    for (size_t i = 0; i < n; i++) {
        ead[i] = kad[i] + k[0] * mad[i] + k[1] * cad[i];
        etd[i] = ktd[i] + k[0] * mtd[i] + k[1] * ctd[i];
        if (i + 1 < n) {
            eao[i] = kao[i] + k[0] * mao[i] + k[1] * cao[i];
            eto[i] = kto[i] + k[0] * mto[i] + k[1] * cto[i];
        }
    }
    factor(n, ead, eao, ipa, cpa);
    factor(n, etd, eto, ipt, cpt);
    for (size_t s = 0; s < n_steps; s++) {
        for (size_t i = 0; i < n; i++) {
            double wa = va[i], wt = radius[i] * vt[i];
            double speed = sqrt(wa * wa + wt * wt);
            double c = speed > 1e-9 ? cap[i] / speed : 0.0;
            fa[i] = grav[i] - c * wa;
            ft[i] = -c * wt * radius[i];
        }
        fa[0] -= hook_n;
        ft[0] += torque_nm;
        rhs_eff(n, fa, mad, mao, cad, cao, ua, va, aa, k, pm, pc, ra);
        rhs_eff(n, ft, mtd, mto, ctd, cto, ut, vt, at, k, pm, pc, rt);
        solve(n, eao, ipa, cpa, ra, un, dp);
        for (size_t i = 0; i < n; i++) {
            double vn = k[1] * (un[i] - ua[i]) - k[4] * va[i] - k[5] * aa[i];
            double an = k[0] * (un[i] - ua[i]) - k[2] * va[i] - k[3] * aa[i];
            ua[i] = un[i];
            va[i] = vn;
            aa[i] = an;
        }
        solve(n, eto, ipt, cpt, rt, un, dp);
        for (size_t i = 0; i < n; i++) {
            double vn = k[1] * (un[i] - ut[i]) - k[4] * vt[i] - k[5] * at[i];
            double an = k[0] * (un[i] - ut[i]) - k[2] * vt[i] - k[3] * at[i];
            ut[i] = un[i];
            vt[i] = vn;
            at[i] = an;
        }
    }
    return 0;
}
