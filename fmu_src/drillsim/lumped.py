"""The SCADA baseline: a 4-degree-of-freedom lumped drill string behind the same ports as the
finite-element plant (``drillsim.simulator.Simulation``).

Torsion (θ clockwise + seen from above): the top drive with the upper share of the string,
J_r, viscous loss c_r, and the BHA with the lower share, J_b, viscous c_b (the string's
friction as an equivalent viscous coefficient), joined by one spring k (the string's
torsional compliance). Axial (u positive downhole): the block with the upper share of the
string, m_r, c_ar, and the BHA share, m_b, c_ab, joined by one spring k_a.

    J_r θ̈_r = T_td − c_r θ̇_r − k (θ_r − θ_b)
    J_b θ̈_b = −c_b θ̇_b + k (θ_r − θ_b) − TOB
    m_r ü_r = G_r − F_hook − c_ar u̇_r + k_a (u_b − u_r)
    m_b ü_b = G_b − c_ab u̇_b − k_a (u_b − u_r) − WOB

Bit (MODEL §5): WOB = k_rock·(bit depth − H) ≥ 0 (the FE model's contact spring); on bottom
the torque on bit is the velocity-dependent law of the thesis's Appendix C (MODEL §5,
"Optional"), TOB(ω) = T_c·(2/π)·[α₁ ω e^(−α₂|ω|) + atan(α₃ ω)], T_c = 350 ft·lbf,
α = (10, 2, 35) (ω the bit speed in rad/s; off bottom TOB = 0). With a mud motor
(MODEL §6) the bit turns at the BHA speed plus the motor's power-curve speed and the stator
puts the same TOB on the BHA. The hole deepens at the ROP of a WOB × RPM look-up table
(``drillsim.rop_table``) instead of the energy balance.

Parameters come from the case (:func:`lumped_parameters_from_case`, documented in
``docs/lumped.md``): k = 1/Σ L_i/(G J_i) (series compliance over the string, = G·J/L for a
uniform pipe); inertias and masses by linear-element lumping (each element's share goes to
the top and the BHA in proportion to its distance from them; a uniform pipe splits in half);
c_b = τ_a·k with τ_a the SCADA analytical time constant of MODEL §8 (thesis Eq. 57),
(SDT/ω_TD)·L/(G·J_pipe), SDT the soft-string friction torque rotating at ω_TD (60 rpm) off
bottom — so c_b/k is τ_a, and c_b = SDT/ω_TD for a uniform pipe; c_r, c_ar, c_ab the FE
model's Rayleigh α_c on the top drive, the block and the string.

Integration per internal step h, inputs held: the linear part exactly (zero-order-hold
matrix exponential, ``scipy.linalg.expm`` once per step size), the bit force (WOB, TOB) as the
average of its values at both ends of the step, solved implicitly (the contact in closed
form against the hole extrapolated to the end of the step with the last ROP, the TOB by
safeguarded Newton in one scalar); the hole deepens by the trapezoidal rule in the table's
ROP. Second order in h (``tests/test_lumped.py`` checks the convergence on bottom).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import kernel as kn
from .case import Case
from .errors import DrillsimError, SimulationError
from .model import Model, model_from
from .rop_table import DEFAULT_TABLE, RopTable, load_rop_table
from .simulator import plan_step
from .torque_drag import node_normal_forces, stribeck_mu
from .units import FTLBF, PSI, RPM, G

#: MODEL §5 (thesis Appendix C): T_c and α of the velocity-dependent TOB law
TOB_SCALE_NM = 350.0 * FTLBF
TOB_ALPHA = (10.0, 2.0, 35.0)
#: top-drive speed at which the string delta torque is turned into a viscous coefficient
REFERENCE_RPM = 60.0


@dataclass(frozen=True)
class LumpedParameters:
    """Parameters of the 4-DOF model, SI (kg·m², N·m·s/rad, N·m/rad, kg, N·s/m, N/m, N, N·m).

    ``top_weight``/``bha_weight``: axial gravity (buoyed, along hole; the block's full weight
    in ``top_weight``) on each mass. ``rop_table``: the ROP table's path or bundled name.
    The last three fields record the derivation (the SDT at ``reference_speed`` and the
    analytical τ of MODEL §8); they do not enter the equations.
    """

    top_inertia: float
    top_damping: float
    bha_inertia: float
    bha_damping: float
    torsional_stiffness: float
    top_mass: float
    top_axial_damping: float
    bha_mass: float
    bha_axial_damping: float
    axial_stiffness: float
    top_weight: float
    bha_weight: float
    tob_scale: float = TOB_SCALE_NM
    tob_alpha: tuple[float, float, float] = TOB_ALPHA
    rop_table: str = DEFAULT_TABLE
    string_delta_torque: float = math.nan
    reference_speed: float = REFERENCE_RPM * RPM
    analytical_time_constant: float = math.nan

    @property
    def time_constant(self) -> float:
        """c_b/k [s]: the lumped model's τ (its slow pole, for J_b → 0)."""
        return self.bha_damping / self.torsional_stiffness

    @property
    def natural_frequency(self) -> float:
        """Undamped torsional natural frequency sqrt(k (J_r + J_b)/(J_r J_b)) [rad/s]."""
        j_r, j_b = self.top_inertia, self.bha_inertia
        return math.sqrt(self.torsional_stiffness * (j_r + j_b) / (j_r * j_b))

    @property
    def axial_natural_frequency(self) -> float:
        """Undamped axial natural frequency sqrt(k_a (m_r + m_b)/(m_r m_b)) [rad/s]."""
        m_r, m_b = self.top_mass, self.bha_mass
        return math.sqrt(self.axial_stiffness * (m_r + m_b) / (m_r * m_b))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


_POSITIVE = ("top_inertia", "bha_inertia", "torsional_stiffness", "top_mass", "bha_mass",
             "axial_stiffness")
_NON_NEGATIVE = ("top_damping", "bha_damping", "top_axial_damping", "bha_axial_damping",
                 "tob_scale", "reference_speed")


def check_parameters(p: LumpedParameters, source: str = "lumped parameters") -> None:
    """Raise DrillsimError naming the first parameter out of its range."""
    for f in fields(p):
        value = getattr(p, f.name)
        if f.name == "rop_table":
            if not isinstance(value, str) or not value.strip():
                raise DrillsimError("must be a file path or a bundled table name", source,
                                    f.name)
            continue
        values = value if f.name == "tob_alpha" else (value,)
        if f.name == "tob_alpha" and len(values) != 3:
            raise DrillsimError("needs three values (α₁, α₂, α₃)", source, f.name)
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise DrillsimError(f"must be a number, got {v!r}", source, f.name)
            if f.name in ("string_delta_torque", "analytical_time_constant") and math.isnan(v):
                continue
            if not math.isfinite(v):
                raise DrillsimError(f"must be finite, got {v!r}", source, f.name)
            if f.name in _POSITIVE and not v > 0:
                raise DrillsimError(f"must be > 0, got {v!r}", source, f.name)
            if (f.name in _NON_NEGATIVE or f.name == "tob_alpha") and v < 0:
                raise DrillsimError(f"must be >= 0, got {v!r}", source, f.name)


# =========================================================================== derivation


def _node_md(model: Model) -> np.ndarray:
    """Measured depth of every node with the string unstretched and the bit at its depth."""
    return model.mesh.node_s_m + (model.bit_depth_m - model.string_length_m)


def string_delta_torque(model: Model, omega_rad_s: float) -> float:
    """SDT [N·m]: torque to rotate the string steadily at ω off bottom, no axial motion.

    Soft-string torque (MODEL §4, ``drillsim.torque_drag``): the frictionless hanging
    tension (top held) gives the node side forces; rotating without axial motion all friction
    is torque, μ(r_c ω)·F_N·r_c at each node (Stribeck μ at the contact speed), plus the
    Rayleigh mass-proportional damping torque α_c·J_string·ω of the FE model.
    """
    md = _node_md(model)
    d_inc, d_azi, sin_inc, cos_inc = model.geometry(md)
    grav = model.gravity_axial_n(cos_inc)
    tension = np.cumsum(grav[::-1])[::-1][1:]  # element e carries the nodes below it
    fn = np.zeros(model.n_nodes)
    node_normal_forces(tension, d_azi, d_inc, sin_inc, model.elem_buoyed_weight_n, fn)
    mu_k, mu_s = model.friction_factors(md)
    radius = model.mesh.node_contact_radius_m
    friction = sum(stribeck_mu(float(mu_k[i]), float(mu_s[i]), float(radius[i]) * omega_rad_s,
                               model.stribeck_velocity_m_s) * float(fn[i] * radius[i])
                   for i in range(model.n_nodes))
    string_inertia = float(np.sum(6.0 * model.mass_torsion.off))
    return friction + model.rayleigh_alpha * string_inertia * omega_rad_s


def _shares(model: Model) -> np.ndarray:
    """Share of each element that goes to the BHA: its mid-point's distance from the top / L."""
    s = model.mesh.node_s_m
    return 0.5 * (s[:-1] + s[1:]) / model.string_length_m


def lumped_parameters_from_case(case: Case | Model | str | Path,
                                overrides: dict[str, Any] | None = None) -> LumpedParameters:
    """Derive the 4-DOF parameters of a case (see the module docstring and docs/lumped.md);
    ``overrides`` replaces any field by name (checked)."""
    from .analysis import analytical_time_constant, pipe_polar_moment

    model = case if isinstance(case, Model) else model_from(case)
    src = model.case.source
    share = _shares(model)
    inertia_e = 6.0 * model.mass_torsion.off  # consistent mass: off-diagonal = m_e/6
    mass_e = 6.0 * model.mass_axial.off
    _, _, _, cos_inc = model.geometry(_node_md(model))
    weight_e = model.elem_buoyed_weight_n * cos_inc
    k_t = 1.0 / float(np.sum(1.0 / model.kt_elem))
    k_a = 1.0 / float(np.sum(1.0 / model.ka_elem))
    omega = REFERENCE_RPM * RPM
    sdt = string_delta_torque(model, omega)
    g_mod = model.case.value("string", "shear_modulus_psi") * PSI
    try:
        polar = pipe_polar_moment(model)
    except DrillsimError:  # no drill pipe: the SCADA formula has no J; use the string's own k
        tau_a = sdt / omega / k_t
    else:
        tau_a = analytical_time_constant(sdt, omega, model.string_length_m, g_mod, polar)
    alpha = model.rayleigh_alpha
    params = LumpedParameters(
        top_inertia=model.top_drive_inertia_kgm2 + float(np.sum(inertia_e * (1.0 - share))),
        top_damping=alpha * model.top_drive_inertia_kgm2,
        bha_inertia=float(np.sum(inertia_e * share)),
        bha_damping=tau_a * k_t,
        torsional_stiffness=k_t,
        top_mass=model.block_mass_kg + float(np.sum(mass_e * (1.0 - share))),
        top_axial_damping=alpha * model.block_mass_kg,
        bha_mass=float(np.sum(mass_e * share)),
        bha_axial_damping=alpha * float(np.sum(mass_e)),
        axial_stiffness=k_a,
        top_weight=model.block_mass_kg * G + float(np.sum(weight_e * (1.0 - share))),
        bha_weight=float(np.sum(weight_e * share)),
        string_delta_torque=sdt, reference_speed=omega, analytical_time_constant=tau_a)
    if overrides:
        known = {f.name for f in fields(LumpedParameters)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise DrillsimError(f"unknown lumped parameter(s) {', '.join(unknown)}; known: "
                                f"{', '.join(sorted(known))}", src, "overrides")
        values = dict(overrides)
        if "tob_alpha" in values:
            values["tob_alpha"] = tuple(float(a) for a in values["tob_alpha"])
        params = replace(params, **values)
    check_parameters(params, src)
    return params


def fmu_defaults(case_name: str) -> dict[str, Any]:
    """LumpedDrillString's entry in the FMU defaults file: the default case and, as start
    values only (the FMU derives them again for the case it runs), its derived parameters."""
    params = lumped_parameters_from_case(case_name)
    starts: dict[str, Any] = {f.name: float(f"{getattr(params, f.name):.12g}")
                              for f in fields(params) if f.name in _POSITIVE + _NON_NEGATIVE
                              or f.name == "tob_scale"}
    starts["rop_table"] = params.rop_table
    return {"case": case_name, "start_values": starts}


# =========================================================================== bit law


def tob_shape(omega_rad_s: float, alpha: tuple[float, float, float]) -> float:
    """(2/π)·[α₁ ω e^(−α₂|ω|) + atan(α₃ ω)] of MODEL §5's velocity-dependent TOB."""
    a1, a2, a3 = alpha
    return (2.0 / math.pi) * (a1 * omega_rad_s * math.exp(-a2 * abs(omega_rad_s))
                              + math.atan(a3 * omega_rad_s))


def tob_shape_slope(omega_rad_s: float, alpha: tuple[float, float, float]) -> float:
    """d(tob_shape)/dω [s/rad]."""
    a1, a2, a3 = alpha
    w = abs(omega_rad_s)
    return (2.0 / math.pi) * (a1 * math.exp(-a2 * w) * (1.0 - a2 * w)
                              + a3 / (1.0 + (a3 * omega_rad_s) ** 2))


def velocity_dependent_tob(omega_rad_s: float, scale_nm: float = TOB_SCALE_NM,
                           alpha: tuple[float, float, float] = TOB_ALPHA) -> float:
    """TOB(ω) = T_c·(2/π)·[α₁ ω e^(−α₂|ω|) + atan(α₃ ω)] [N·m] (MODEL §5, thesis App. C)."""
    return scale_nm * tob_shape(omega_rad_s, alpha)


# =========================================================================== simulation


def _zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[list[list[float]], list[list[float]]]:
    """Exact discretisation of ẋ = A x + B w for w held over h: (Φ, Γ) as nested lists."""
    from scipy.linalg import expm

    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    e = expm(aug * h)
    return e[:n, :n].tolist(), e[:n, n:].tolist()


def _matvec(phi: list[list[float]], x: list[float]) -> list[float]:
    return [r[0] * x[0] + r[1] * x[1] + r[2] * x[2] + r[3] * x[3] for r in phi]


STATE_KEYS = ("time", "xt", "xa", "hole", "wob", "tob", "dp", "motor_speed", "rop",
              "bit_speed", "inputs")


class LumpedSimulation:
    """The 4-DOF plant with ``Simulation``'s interface: ``step(hook_N, torque_Nm, flow_m3s,
    duration_s)`` returns the same output keys (``drillsim.simulator.OUTPUT_NAMES``);
    ``get_state``/``set_state`` (JSON-serialisable), ``static_hook_load_n``, ``time``,
    ``tool_face_deg()``. For tools written against the FE plant it also offers ``ut``/``vt``
    (angle and speed of [top, BHA]) and ``sc`` (the FE kernel's scalar layout, ``kernel.S_*``).

    Starts at static equilibrium: hanging from the block at rest (hook load = static hook
    load), bit at the case's bit depth; on bottom (WOB 0) when the hole depth is the bit depth.
    """

    def __init__(self, model: Model | Case | str | Path,
                 params: LumpedParameters | dict[str, Any] | None = None,
                 dt: float | None = None, rop_table: RopTable | None = None):
        self.model = model if isinstance(model, Model) else model_from(model)
        m = self.model
        if isinstance(params, LumpedParameters):
            check_parameters(params, m.case.source)
            self.params = params
        else:
            self.params = lumped_parameters_from_case(m, params)
        p = self.params
        self.dt = float(dt if dt is not None else m.case.value("solver", "dt_s"))
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise DrillsimError(f"internal step must be > 0, got {dt}", where="dt")
        self.rop_table = rop_table if rop_table is not None else load_rop_table(
            p.rop_table, m.case.folder)
        self.k_rock = m.rock_stiffness_n_m
        self.motor = m.motor
        self.block_mass = min(m.block_mass_kg, p.top_mass)
        self.top_drive_inertia = min(m.top_drive_inertia_kgm2, p.top_inertia)
        self.static_hook_load_n = p.top_weight + p.bha_weight
        self._build_matrices()
        self._disc: dict[float, tuple[Any, ...]] = {}
        # static equilibrium: top at rest at 0, spring stretched by the BHA's weight
        stretch = p.bha_weight / p.axial_stiffness
        self.md_ref_bit = m.bit_depth_m - stretch
        self.xt = [0.0, 0.0, 0.0, 0.0]  # θ_r, θ_b, ω_r, ω_b
        self.xa = [0.0, stretch, 0.0, 0.0]  # u_r, u_b, v_r, v_b
        on_bottom = m.hole_depth_m <= m.bit_depth_m + 1e-9
        self.hole = m.bit_depth_m if on_bottom else m.hole_depth_m
        self.wob = self.tob = self.dp = self.motor_speed = self.rop = self.bit_speed = 0.0
        self._time = 0.0
        self.inputs = [self.static_hook_load_n, 0.0, 0.0]

    # ------------------------------------------------------------------ matrices
    def _build_matrices(self) -> None:
        p = self.params
        j_r, j_b, k = p.top_inertia, p.bha_inertia, p.torsional_stiffness
        self.a_t = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                             [-k / j_r, k / j_r, -p.top_damping / j_r, 0],
                             [k / j_b, -k / j_b, 0, -p.bha_damping / j_b]], dtype=float)
        self.b_t = np.array([[0, 0], [0, 0], [1 / j_r, 0], [0, -1 / j_b]], dtype=float)
        m_r, m_b, ka = p.top_mass, p.bha_mass, p.axial_stiffness
        self.a_a = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                             [-ka / m_r, ka / m_r, -p.top_axial_damping / m_r, 0],
                             [ka / m_b, -ka / m_b, 0, -p.bha_axial_damping / m_b]], dtype=float)
        # inputs: top force (G_r − F_hook), BHA force G_b, WOB (resisting)
        self.b_a = np.array([[0, 0, 0], [0, 0, 0], [1 / m_r, 0, 0], [0, 1 / m_b, -1 / m_b]],
                            dtype=float)

    def _discrete(self, h: float) -> tuple[Any, ...]:
        key = round(h, 15)
        if key not in self._disc:
            self._disc[key] = (*_zoh(self.a_t, self.b_t, h), *_zoh(self.a_a, self.b_a, h))
        return self._disc[key]

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        return self._time

    def step(self, hook_load_n: float, top_drive_torque_nm: float, pump_flow_m3_s: float = 0.0,
             duration_s: float | None = None) -> dict[str, Any]:
        """Hold the inputs for ``duration_s`` (default one internal step); return outputs."""
        duration, n_steps = plan_step(hook_load_n, top_drive_torque_nm, pump_flow_m3_s,
                                      duration_s, self.dt)
        h = duration / n_steps
        disc = self._discrete(h)
        no_load = (self.motor.speed_per_flow * pump_flow_m3_s
                   if self.motor is not None and pump_flow_m3_s > 0 else 0.0)
        saved = self.get_state()
        for _ in range(n_steps):
            self._advance(h, disc, float(hook_load_n), float(top_drive_torque_nm), no_load)
        if not all(math.isfinite(v) for v in (*self.xt, *self.xa, self.hole, self.tob)):
            self.set_state(saved)
            raise SimulationError(f"non-finite state at t = {self._time:.6f} s (inputs: hook "
                                  f"{hook_load_n} N, torque {top_drive_torque_nm} N·m)")
        self._time = saved["time"] + duration
        self.inputs = [float(hook_load_n), float(top_drive_torque_nm), float(pump_flow_m3_s)]
        return self.outputs()

    def _advance(self, h: float, disc: tuple[Any, ...], hook: float, torque: float,
                 no_load: float) -> None:
        phi_t, gam_t, phi_a, gam_a = disc
        p = self.params
        # --- axial: contact force averaged over the step, closed form (piecewise linear)
        fa = (p.top_weight - hook, p.bha_weight, 0.5 * self.wob)
        xa = _matvec(phi_a, self.xa)
        xa = [xa[i] + gam_a[i][0] * fa[0] + gam_a[i][1] * fa[1] + gam_a[i][2] * fa[2]
              for i in range(4)]
        g = -0.5 * gam_a[1][2]  # u_b⁺ = u_lin − g·WOB⁺ (g > 0)
        # the hole as it will be at the end of the step, extrapolated with the last ROP
        hole_end = self.hole + h * self.rop
        gap = self.md_ref_bit + xa[1] - hole_end
        wob = 0.0
        if gap > 0.0:
            wob = self.k_rock * gap / (1.0 + g * self.k_rock)
            xa = [xa[i] + gam_a[i][2] * 0.5 * wob for i in range(4)]
        # --- torsion: TOB averaged over the step, implicit in the end value
        xt = _matvec(phi_t, self.xt)
        xt = [xt[i] + gam_t[i][0] * torque + gam_t[i][1] * 0.5 * self.tob for i in range(4)]
        running = self.motor is not None and no_load > 0.0
        tob, motor = 0.0, no_load if running else 0.0
        if wob > 0.0:
            tob, _, motor = self._solve_tob(xt[3], -0.5 * gam_t[3][1], no_load)
            xt = [xt[i] + gam_t[i][1] * 0.5 * tob for i in range(4)]
        # --- hole: trapezoidal in the table's ROP, never past the bit
        bit_md = self.md_ref_bit + xa[1]
        rop = 0.0
        if wob > 0.0:
            rop = self.rop_table.rop_m_s(wob, xt[3] + motor)
            new_hole = min(self.hole + 0.5 * h * (self.rop + rop), max(self.hole, bit_md))
            self.hole = new_hole
            wob = self.k_rock * max(0.0, bit_md - self.hole)
        self.xa, self.xt = xa, xt
        self.wob, self.tob, self.rop = wob, tob, rop
        self.bit_speed, self.motor_speed = xt[3] + motor, motor
        self.dp = max(tob, 0.0) / self.motor.torque_per_pa if running else 0.0
        self._time += h

    def _solve_tob(self, omega_lin: float, gamma: float, no_load: float
                   ) -> tuple[float, float, float]:
        """TOB⁺ with ω_b⁺ = ω_lin − γ·TOB⁺ and TOB⁺ = T_c·f(ω_b⁺ + motor speed(TOB⁺)).

        Safeguarded Newton on R(T) = T − T_c f(ω_bit(T)) in a bracket where R changes sign
        (|f| < 2.5 for α ≥ 0, so ±3 T_c + 1 N·m brackets every root). Returns (TOB, bit speed,
        motor speed)."""
        p = self.params
        tc, alpha = p.tob_scale, p.tob_alpha
        motor = self.motor if no_load > 0.0 else None
        stall = motor.stall_torque_nm if motor is not None else math.inf

        def bit(t: float) -> tuple[float, float, float]:
            n_m = no_load * max(0.0, 1.0 - max(t, 0.0) / stall) if motor is not None else 0.0
            dn = -no_load / stall if motor is not None and 0.0 < t < stall else 0.0
            return omega_lin - gamma * t + n_m, n_m, -gamma + dn

        lo, hi = -3.0 * tc - 1.0, 3.0 * tc + 1.0
        t = min(max(self.tob, lo), hi)
        for _ in range(100):
            w, _n, dw = bit(t)
            r = t - tc * tob_shape(w, alpha)
            if abs(r) <= 1e-10 * (1.0 + tc):
                break
            if r > 0:
                hi = t
            else:
                lo = t
            dr = 1.0 - tc * tob_shape_slope(w, alpha) * dw
            t_new = t - r / dr if dr > 0 else 0.5 * (lo + hi)
            if not lo < t_new < hi:
                t_new = 0.5 * (lo + hi)
            t = t_new
        w, n_m, _ = bit(t)
        return t, w, n_m

    # ------------------------------------------------------------------ results
    def _accelerations(self) -> tuple[float, float]:
        """θ̈_r and ü_r now, from the equations of motion with the last inputs."""
        p = self.params
        hook, torque, _ = self.inputs
        th_r, th_b, w_r, _ = self.xt
        u_r, u_b, v_r, _ = self.xa
        acc_t = (torque - p.top_damping * w_r
                 - p.torsional_stiffness * (th_r - th_b)) / p.top_inertia
        acc_a = (p.top_weight - hook - p.top_axial_damping * v_r
                 + p.axial_stiffness * (u_b - u_r)) / p.top_mass
        return acc_t, acc_a

    def outputs(self) -> dict[str, Any]:
        """The FE plant's output keys, SI. ``surface_torque`` and ``hook_load_measured`` are
        the sensors between the rig (top-drive inertia, block mass of the case) and the
        string: T_td − J_td θ̈_r − c_r θ̇_r and F_hook − m_block (g − ü_r) + c_ar u̇_r."""
        p = self.params
        hook, torque, _ = self.inputs
        acc_t, acc_a = self._accelerations()
        bit_depth = self.md_ref_bit + self.xa[1]
        return {
            "tool_face": self.tool_face_deg(),
            "wob": self.wob,
            "tob": self.tob,
            "surface_torque": torque - self.top_drive_inertia * acc_t
            - p.top_damping * self.xt[2],
            "hook_load_measured": hook - self.block_mass * (G - acc_a)
            + p.top_axial_damping * self.xa[2],
            "top_drive_speed": self.xt[2],
            "top_drive_angle": self.xt[0],
            "block_velocity": self.xa[2],
            "block_position": self.xa[0],
            "bit_speed": self.bit_speed,
            "bit_depth": bit_depth,
            "hole_depth": self.hole,
            "rop": self.rop,
            "motor_differential_pressure": self.dp,
            "on_bottom": bool(bit_depth >= self.hole - 1e-9),
            "motor_speed": self.motor_speed,
        }

    def tool_face_deg(self) -> float:
        """Motor-bend orientation: BHA angle + scribe offset, wrapped to [0, 360)."""
        return float((math.degrees(self.xt[1]) + self.model.tool_face_offset_deg) % 360.0)

    @property
    def ut(self) -> np.ndarray:
        """Angles [rad] of [top, BHA] (the FE plant's per-node ``ut``, two nodes here)."""
        return np.array(self.xt[:2])

    @property
    def vt(self) -> np.ndarray:
        """Speeds [rad/s] of [top, BHA]."""
        return np.array(self.xt[2:])

    @property
    def sc(self) -> np.ndarray:
        """The scalars in the FE kernel's layout (``kernel.S_*``), read-only copy."""
        sc = np.zeros(kn.N_SCALARS)
        sc[kn.S_HOLE] = self.hole
        sc[kn.S_CONTACT] = 1.0 if self.md_ref_bit + self.xa[1] >= self.hole - 1e-9 else 0.0
        sc[kn.S_WOB], sc[kn.S_TOB] = self.wob, self.tob
        sc[kn.S_MOTOR_TORQUE] = self.tob if self.motor_speed > 0 else 0.0
        sc[kn.S_MOTOR_SPEED], sc[kn.S_ROP] = self.motor_speed, self.rop
        sc[kn.S_BIT_SPEED], sc[kn.S_DP], sc[kn.S_TIME] = self.bit_speed, self.dp, self._time
        return sc

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict[str, Any]:
        """The complete numerical state, JSON-serialisable."""
        return {"time": self._time, "xt": list(self.xt), "xa": list(self.xa),
                "hole": self.hole, "wob": self.wob, "tob": self.tob, "dp": self.dp,
                "motor_speed": self.motor_speed, "rop": self.rop, "bit_speed": self.bit_speed,
                "inputs": list(self.inputs), "model": "lumped4"}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from ``get_state`` (of a lumped simulation of the same case)."""
        missing = [k for k in STATE_KEYS if k not in state]
        if missing or state.get("model") != "lumped4":
            raise DrillsimError(f"not a lumped-model state (missing {missing or 'model tag'})",
                                where="state")
        self._time = float(state["time"])
        self.xt = [float(v) for v in state["xt"]]
        self.xa = [float(v) for v in state["xa"]]
        for key in ("hole", "wob", "tob", "dp", "motor_speed", "rop", "bit_speed"):
            setattr(self, key, float(state[key]))
        self.inputs = [float(v) for v in state["inputs"]]


__all__ = ["LumpedParameters", "LumpedSimulation", "REFERENCE_RPM", "TOB_ALPHA", "TOB_SCALE_NM",
           "check_parameters", "lumped_parameters_from_case", "string_delta_torque",
           "velocity_dependent_tob"]
