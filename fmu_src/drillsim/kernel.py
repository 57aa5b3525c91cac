"""Newmark-β time stepping of the drill string with set-valued (stick/slip) friction.

Method (MODEL §7, average acceleration α = 1/4, δ = 1/2): per family (axial u, torsional θ)
K_eff U⁺ = F_eff + F_fric(U̇⁺) with the constant tridiagonal K_eff = K + a₀M + a₁C.
Friction at each contact node is Coulomb's set-valued law in the plane of the contact
velocity (u̇, r_c θ̇); it is solved *implicitly* with an active set per node:

* **stick**: the node's new velocity is zero (U⁺ = U + (a₄U̇ + a₅Ü)/a₁); its row of K_eff is
  replaced by that constraint and the friction force is the reaction (row residual). It stays
  stuck while |reaction| ≤ μ_s F_N, else it is released, slipping along the reaction.
* **slip**: friction is the known force μ(|v|) F_N along −v̂, with v̂ from the current iterate;
  when the new velocity points along the friction force (the force would have reversed the
  motion) the node sticks.

Each iteration is one O(n) tridiagonal (Thomas) solve per family; when no row is replaced the
solve uses K_eff factored once at start-up (a bit on bottom only changes the last pivot). The
bit/rock contact is a unilateral spring k_rock handled in the same active set. A string at rest
under loads below breakaway therefore stays exactly at rest (no creep), and there is no
regularisation parameter to tune. Normal forces use the tension at the start of the step;
bit and motor torques use the WOB at the start of the step (explicit, one step lag).

The bit: with a motor and flow, the string's bottom node gets the stator's reactive torque
−min(TOB, T_stall). Without a motor (or with no flow, rotor locked) the bit is a torsional
Coulomb element at the bottom node with capacity TOB = μ_b·WOB·D/3 (it sticks when not
turning). Cutting: H⁺ = H + dt·ω_bit·TOB/(A_b·CSF), taken semi-implicitly in H.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit
from .bit import cutting_rate, torque_on_bit
from .motor import motor_speed
from .torque_drag import node_normal_forces, stribeck_mu

# indices into the scalar state vector ``sc``
S_HOLE, S_CONTACT, S_BIT_STICK, S_BIT_SIGN, S_WOB, S_TOB, S_MOTOR_TORQUE = 0, 1, 2, 3, 4, 5, 6
S_MOTOR_SPEED, S_ROP, S_BIT_SPEED, S_ITER_MAX, S_NONCONV, S_DP, S_TIME, S_STEPS = (
    7, 8, 9, 10, 11, 12, 13, 14)
N_SCALARS = 15
# indices into the parameter vector ``par``
P_MU_B, P_D_BIT, P_A_BIT, P_CSF, P_K_ROCK, P_THRESHOLD, P_MD_REF_BIT, P_VS = 0, 1, 2, 3, 4, 5, 6, 7
P_HAS_MOTOR, P_TORQUE_PER_PA, P_STALL_PA, P_MAX_ITER = 8, 9, 10, 11
N_PARAMS = 12
# rows of the work array
(W_RA, W_RT, W_BA, W_BT, W_UA, W_UT, W_VA, W_VT, W_CP, W_DP, W_TENS, W_FN, W_CAP, W_FK,
 W_FRA, W_FRT, W_FIXA, W_FIXT) = range(18)
N_WORK = 18


def newmark_coefficients(dt: float, alpha: float = 0.25, delta: float = 0.5) -> np.ndarray:
    """a₀…a₇ of MODEL §7 followed by dt."""
    return np.array([
        1.0 / (alpha * dt * dt), delta / (alpha * dt), 1.0 / (alpha * dt),
        1.0 / (2.0 * alpha) - 1.0, delta / alpha - 1.0, dt / 2.0 * (delta / alpha - 2.0),
        dt * (1.0 - delta), delta * dt, dt,
    ])


@jit
def factor_tridiagonal(diag: np.ndarray, off: np.ndarray, inv_piv: np.ndarray,
                       cp: np.ndarray) -> None:
    """LU (Thomas) factors of a symmetric tridiagonal matrix: inverse pivots and c′."""
    n = diag.size
    inv_piv[0] = 1.0 / diag[0]
    for i in range(1, n):
        cp[i - 1] = off[i - 1] * inv_piv[i - 1]
        inv_piv[i] = 1.0 / (diag[i] - off[i - 1] * cp[i - 1])
    cp[n - 1] = 0.0


@jit
def solve_factored(off: np.ndarray, inv_piv: np.ndarray, cp: np.ndarray, last_pivot_inv: float,
                   rhs: np.ndarray, x: np.ndarray, dp: np.ndarray) -> None:
    """Solve with pre-factored K_eff (last pivot replaceable, for the bit spring)."""
    n = rhs.size
    dp[0] = rhs[0] * inv_piv[0]
    for i in range(1, n - 1):
        dp[i] = (rhs[i] - off[i - 1] * dp[i - 1]) * inv_piv[i]
    dp[n - 1] = (rhs[n - 1] - off[n - 2] * dp[n - 2]) * last_pivot_inv
    x[n - 1] = dp[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = dp[i] - cp[i] * x[i + 1]


@jit
def solve_masked(diag: np.ndarray, off: np.ndarray, extra_last: float, fixed: np.ndarray,
                 rhs: np.ndarray, x: np.ndarray, cp: np.ndarray, dp: np.ndarray) -> None:
    """Thomas solve of K_eff with the rows where ``fixed`` != 0 replaced by x_i = rhs_i."""
    n = diag.size
    for i in range(n):
        if fixed[i] != 0.0:
            lo, d, up = 0.0, 1.0, 0.0
        else:
            lo = off[i - 1] if i > 0 else 0.0
            d = diag[i] + (extra_last if i == n - 1 else 0.0)
            up = off[i] if i < n - 1 else 0.0
        if i == 0:
            cp[0] = up / d
            dp[0] = rhs[0] / d
        else:
            m = d - lo * cp[i - 1]
            cp[i] = up / m
            dp[i] = (rhs[i] - lo * dp[i - 1]) / m
    x[n - 1] = dp[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = dp[i] - cp[i] * x[i + 1]


@jit
def row_times(diag: np.ndarray, off: np.ndarray, x: np.ndarray, i: int) -> float:
    """(A x)_i for a symmetric tridiagonal A."""
    n = diag.size
    s = diag[i] * x[i]
    if i > 0:
        s += off[i - 1] * x[i - 1]
    if i < n - 1:
        s += off[i] * x[i + 1]
    return s


@jit
def effective_rhs(force: np.ndarray, md: np.ndarray, mo: np.ndarray, cd: np.ndarray,
                  co_: np.ndarray, u: np.ndarray, v: np.ndarray, a: np.ndarray,
                  co: np.ndarray, out: np.ndarray) -> None:
    """F_eff = F + M(a₀U + a₂U̇ + a₃Ü) + C(a₁U + a₄U̇ + a₅Ü) for tridiagonal M and C."""
    n = u.size
    a0, a1, a2, a3, a4, a5 = co[0], co[1], co[2], co[3], co[4], co[5]
    for i in range(n):
        pm = a0 * u[i] + a2 * v[i] + a3 * a[i]
        pc = a1 * u[i] + a4 * v[i] + a5 * a[i]
        s = force[i] + md[i] * pm + cd[i] * pc
        if i > 0:
            qm = a0 * u[i - 1] + a2 * v[i - 1] + a3 * a[i - 1]
            qc = a1 * u[i - 1] + a4 * v[i - 1] + a5 * a[i - 1]
            s += mo[i - 1] * qm + co_[i - 1] * qc
        if i < n - 1:
            qm = a0 * u[i + 1] + a2 * v[i + 1] + a3 * a[i + 1]
            qc = a1 * u[i + 1] + a4 * v[i + 1] + a5 * a[i + 1]
            s += mo[i] * qm + co_[i] * qc
        out[i] = s


@jit
def advance(n_steps: int, co: np.ndarray, par: np.ndarray, hook_n: float, torque_nm: float,
            motor_no_load_rad_s: float,
            ka: np.ndarray, mad: np.ndarray, mao: np.ndarray, cad: np.ndarray, cao: np.ndarray,
            ead: np.ndarray, eao: np.ndarray, ea_ipiv: np.ndarray, ea_cp: np.ndarray,
            mtd: np.ndarray, mto: np.ndarray, ctd: np.ndarray, cto: np.ndarray,
            etd: np.ndarray, eto: np.ndarray, et_ipiv: np.ndarray, et_cp: np.ndarray,
            grav: np.ndarray, d_azi: np.ndarray, d_inc: np.ndarray, sin_inc: np.ndarray,
            weight: np.ndarray, mu_k: np.ndarray, mu_s: np.ndarray, radius: np.ndarray,
            ua: np.ndarray, va: np.ndarray, aa: np.ndarray,
            ut: np.ndarray, vt: np.ndarray, at: np.ndarray,
            stick: np.ndarray, fda: np.ndarray, fdt: np.ndarray, sc: np.ndarray,
            wk: np.ndarray) -> int:
    """Advance ``n_steps`` Newmark steps with constant inputs. Returns 0, or 1 on a
    non-finite state (the state is then left at the last good step)."""
    n = ua.size
    last = n - 1
    a0, a1, a2, a3, a4, a5 = co[0], co[1], co[2], co[3], co[4], co[5]
    dt = co[8]
    mu_b, d_bit, a_bit, csf = par[P_MU_B], par[P_D_BIT], par[P_A_BIT], par[P_CSF]
    k_rock, threshold = par[P_K_ROCK], par[P_THRESHOLD]
    md_ref_bit, v_s = par[P_MD_REF_BIT], par[P_VS]
    has_motor = par[P_HAS_MOTOR] > 0.5 and motor_no_load_rad_s > 0.0
    torque_per_pa, stall_pa = par[P_TORQUE_PER_PA], par[P_STALL_PA]
    max_iter = int(par[P_MAX_ITER])
    ra, rt, ba, bt = wk[W_RA], wk[W_RT], wk[W_BA], wk[W_BT]
    una, unt, vna, vnt = wk[W_UA], wk[W_UT], wk[W_VA], wk[W_VT]
    cp, dp, tens, fn, cap, fk = wk[W_CP], wk[W_DP], wk[W_TENS], wk[W_FN], wk[W_CAP], wk[W_FK]
    fra, frt, fixa, fixt = wk[W_FRA], wk[W_FRT], wk[W_FIXA], wk[W_FIXT]
    # the last pivot of the factored axial K_eff with the bit spring added
    last_plain_inv = ea_ipiv[last]
    last_contact_inv = 1.0 / (ead[last] + k_rock - eao[last - 1] * ea_cp[last - 1])
    dir_tol = 1e-7
    for _step in range(n_steps):
        hole = sc[S_HOLE]
        wob = sc[S_WOB]
        # --- normal forces and friction capacities from the tension at the start of the step
        for e in range(n - 1):
            tens[e] = ka[e] * (ua[e + 1] - ua[e])
        node_normal_forces(tens[: n - 1], d_azi, d_inc, sin_inc, weight, fn)
        for i in range(n):
            cap[i] = mu_s[i] * fn[i]
        # --- bit torque from the WOB at the start of the step
        tob_demand = torque_on_bit(mu_b, wob, d_bit)
        motor_torque = 0.0
        bit_cap = 0.0
        if has_motor:
            stall_torque = torque_per_pa * stall_pa
            motor_torque = tob_demand if tob_demand < stall_torque else stall_torque
        else:
            bit_cap = tob_demand
        # --- effective right-hand sides (external loads, no friction yet)
        for i in range(n):
            ba[i] = grav[i]
            bt[i] = 0.0
        ba[0] -= hook_n
        bt[0] += torque_nm
        bt[last] -= motor_torque
        effective_rhs(ba, mad, mao, cad, cao, ua, va, aa, co, ra)
        effective_rhs(bt, mtd, mto, ctd, cto, ut, vt, at, co, rt)
        contact = sc[S_CONTACT] > 0.5
        bit_stick = sc[S_BIT_STICK] > 0.5
        if bit_cap <= 0.0:
            bit_stick = False
        bit_sign = sc[S_BIT_SIGN]
        # kinetic friction magnitude from the speed at the start of the step
        for i in range(n):
            speed = math.sqrt(va[i] ** 2 + (radius[i] * vt[i]) ** 2)
            fk[i] = stribeck_mu(mu_k[i], mu_s[i], speed, v_s) * fn[i]
        converged = False
        it = 0
        while it < max_iter:
            it += 1
            # assemble constrained systems
            any_fix_a = False
            any_fix_t = False
            for i in range(n):
                ba[i] = ra[i]
                bt[i] = rt[i]
                fixa[i] = 0.0
                fixt[i] = 0.0
                if cap[i] > 0.0:
                    if stick[i] != 0:
                        fixa[i] = 1.0
                        ba[i] = ua[i] + (a4 * va[i] + a5 * aa[i]) / a1
                        any_fix_a = True
                        if radius[i] > 0.0:
                            fixt[i] = 1.0
                            bt[i] = ut[i] + (a4 * vt[i] + a5 * at[i]) / a1
                            any_fix_t = True
                    else:
                        ba[i] += fk[i] * fda[i]
                        bt[i] += fk[i] * radius[i] * fdt[i]
            if bit_cap > 0.0:
                if bit_stick:
                    if fixt[last] == 0.0:
                        fixt[last] = 1.0
                        bt[last] = ut[last] + (a4 * vt[last] + a5 * at[last]) / a1
                        any_fix_t = True
                else:
                    bt[last] += bit_cap * bit_sign
            if contact:
                ba[last] += k_rock * (hole - md_ref_bit) if fixa[last] == 0.0 else 0.0
            extra = k_rock if contact else 0.0
            if any_fix_a:
                solve_masked(ead, eao, extra, fixa, ba, una, cp, dp)
            else:
                solve_factored(eao, ea_ipiv, ea_cp, last_contact_inv if contact
                               else last_plain_inv, ba, una, dp)
            if any_fix_t:
                solve_masked(etd, eto, 0.0, fixt, bt, unt, cp, dp)
            else:
                solve_factored(eto, et_ipiv, et_cp, et_ipiv[last], bt, unt, dp)
            for i in range(n):
                vna[i] = a1 * (una[i] - ua[i]) - a4 * va[i] - a5 * aa[i]
                vnt[i] = a1 * (unt[i] - ut[i]) - a4 * vt[i] - a5 * at[i]
            # --- check the active set
            changed = False
            for i in range(n):
                if cap[i] <= 0.0:
                    fra[i] = 0.0
                    frt[i] = 0.0
                    continue
                r = radius[i]
                if stick[i] != 0:
                    rxa = row_times(ead, eao, una, i) - ra[i]
                    if i == last and contact:
                        rxa += k_rock * una[i] - k_rock * (hole - md_ref_bit)
                    rxt = 0.0
                    if r > 0.0:
                        rxt = row_times(etd, eto, unt, i) - rt[i]
                        if i == last and bit_cap > 0.0:
                            if not bit_stick:
                                rxt -= bit_cap * bit_sign
                            else:  # the bit holds first, the wall takes the rest
                                held = rxt if abs(rxt) <= bit_cap else math.copysign(bit_cap, rxt)
                                rxt -= held
                        mag = math.sqrt(rxa * rxa + (rxt / r) ** 2)
                    else:
                        mag = abs(rxa)
                    fra[i] = rxa
                    frt[i] = rxt
                    if mag > cap[i] * (1.0 + 1e-12):
                        stick[i] = 0
                        fda[i] = rxa / mag
                        fdt[i] = (rxt / r) / mag if r > 0.0 else 0.0
                        fk[i] = mu_k[i] * fn[i]
                        changed = True
                else:
                    wa = vna[i]
                    wt = r * vnt[i]
                    speed = math.sqrt(wa * wa + wt * wt)
                    fra[i] = fk[i] * fda[i]
                    frt[i] = fk[i] * r * fdt[i]
                    if wa * fda[i] + wt * fdt[i] > 0.0:
                        stick[i] = 1
                        changed = True
                    elif speed > 0.0:
                        nda = -wa / speed
                        ndt = -wt / speed
                        fnew = stribeck_mu(mu_k[i], mu_s[i], speed, v_s) * fn[i]
                        if (abs(nda - fda[i]) > dir_tol or abs(ndt - fdt[i]) > dir_tol
                                or abs(fnew - fk[i]) > dir_tol * (fk[i] + 1e-30)):
                            fda[i] = nda
                            fdt[i] = ndt
                            fk[i] = fnew
                            changed = True
            if bit_cap > 0.0:
                if bit_stick:
                    if fixt[last] != 0.0 and not (cap[last] > 0.0 and stick[last] != 0
                                                    and radius[last] > 0.0):
                        rb = row_times(etd, eto, unt, last) - rt[last]
                        if cap[last] > 0.0 and stick[last] == 0:
                            rb -= fk[last] * radius[last] * fdt[last]
                        if abs(rb) > bit_cap * (1.0 + 1e-12):
                            bit_stick = False
                            bit_sign = math.copysign(1.0, rb)
                            changed = True
                else:
                    w_bit = vnt[last]
                    if w_bit * bit_sign > 0.0:
                        bit_stick = True
                        changed = True
                    elif w_bit != 0.0 and bit_sign != -math.copysign(1.0, w_bit):
                        bit_sign = -math.copysign(1.0, w_bit)
                        changed = True
            penetration = md_ref_bit + una[last] - hole
            if contact and penetration < 0.0:
                contact = False
                changed = True
            elif not contact and penetration > 0.0:
                contact = True
                changed = True
            if not changed:
                converged = True
                break
        # --- accept the step
        for i in range(n):
            ana = a0 * (una[i] - ua[i]) - a2 * va[i] - a3 * aa[i]
            ant = a0 * (unt[i] - ut[i]) - a2 * vt[i] - a3 * at[i]
            if not (math.isfinite(una[i]) and math.isfinite(unt[i])):
                return 1
            ua[i] = una[i]
            ut[i] = unt[i]
            if fixa[i] != 0.0:
                va[i] = 0.0
                aa[i] = 0.0
            else:
                va[i] = vna[i]
                aa[i] = ana
            if fixt[i] != 0.0:
                vt[i] = 0.0
                at[i] = 0.0
            else:
                vt[i] = vnt[i]
                at[i] = ant
        # --- bit, motor and cutting
        x_bit = md_ref_bit + ua[last]
        wob_now = k_rock * (x_bit - hole) if contact and x_bit > hole else 0.0
        tob_now = torque_on_bit(mu_b, wob_now, d_bit)
        n_motor = 0.0
        dp_now = 0.0
        if has_motor:
            stall_torque = torque_per_pa * stall_pa
            tq = tob_now if tob_now < stall_torque else stall_torque
            dp_now = tq / torque_per_pa
            n_motor = motor_speed(motor_no_load_rad_s, dp_now, stall_pa)
            tob_now = tq
        elif bit_cap > 0.0 and bit_stick:
            tob_now = min(tob_now, abs(row_times(etd, eto, unt, last) - rt[last]))
        bit_speed = vt[last] + n_motor
        rop = 0.0
        if contact and wob_now > 0.0 and bit_speed > threshold:
            # semi-implicit in H: the cutting rate is proportional to (x_bit − H)
            beta = cutting_rate(bit_speed, tob_now, a_bit, csf) / (x_bit - hole)
            new_hole = (hole + dt * beta * x_bit) / (1.0 + dt * beta)
            rop = (new_hole - hole) / dt
            hole = new_hole
            wob_now = k_rock * (x_bit - hole)
        sc[S_HOLE] = hole
        sc[S_CONTACT] = 1.0 if contact else 0.0
        sc[S_BIT_STICK] = 1.0 if bit_stick else 0.0
        sc[S_BIT_SIGN] = bit_sign
        sc[S_WOB] = wob_now
        sc[S_TOB] = tob_now
        sc[S_MOTOR_TORQUE] = motor_torque
        sc[S_MOTOR_SPEED] = n_motor
        sc[S_DP] = dp_now
        sc[S_ROP] = rop
        sc[S_BIT_SPEED] = bit_speed
        if it > sc[S_ITER_MAX]:
            sc[S_ITER_MAX] = it
        if not converged:
            sc[S_NONCONV] += 1.0
        sc[S_TIME] += dt
        sc[S_STEPS] += 1.0
    return 0
