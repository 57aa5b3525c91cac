"""T_d and τ while sliding: what a slide-drilling tool-face controller actually faces.

Off bottom and at rest, Coulomb friction holds the string: a top-drive move first winds up
twist, the housing then follows late and quickly (mostly dead time, see ``analysis``). While
sliding, the string moves axially at the ROP, the contact velocity (u̇, r θ̇) is nearly
axial, and the torsional component of the friction force, −μF_N·r θ̇/|v|, is a *viscous*
torque with coefficient μF_N r²/u̇ per contact: the tool face creeps after a top-drive move
with a long time constant that grows with friction and MD and falls with ROP.

Experiment (:func:`slide_step_test`): the case's string slides on bottom with the motor
running (``flow_gpm``) at ``rop_ft_per_h`` (draw-works PI, tuned for the bit: on bottom the
block sees the bit as a damper dWOB/dROP = 3·A_b·CSF/(ω·μ_b·D_b)), the top drive held still
by its PI; after ``settle_s`` the top drive is turned by ``move_deg`` at ``move_rpm`` and the
tool face (unwrapped) is recorded for ``observe_s``. The same slide is run a second time
without the move (the reference). The response to the move is the difference of the two
runs. It removes the reactive-torque walk, which goes on long after the tag (its own lag is
about τ, so at depth it is still walking at the move), as far as the two responses add. T_d
and τ then follow the thresholds of :func:`drillsim.analysis.identification.identify_response`
(2 % onset, 63.2 % point, FOPDT correction), K the difference's final value per degree of
move. ``drift_deg_per_s`` is the reference's walk rate over the last ``drift_window_s``
before the move, ``walk_after_move_deg`` its walk from the move to the end. The test is
invalid (T_d, τ NaN, ``valid`` False, ``invalid_reason``) when the two runs differ before the
move or the bit left the bottom in either run.

Analytical estimate beside it (the viscous analogue of thesis Eq. 57): τ_v = c/k with
c = Σ μ_k F_N r_c²/|u̇| over the sliding contacts just before the move and k = G·J_pipe/L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drillsim.analysis.identification import Identification, identify_response, pipe_polar_moment
from drillsim.case import Case, load_case
from drillsim.control.runner import ClosedLoop
from drillsim.control.tuning import bit_damper_n_s_per_m
from drillsim.errors import DrillsimError
from drillsim.units import GPM, PSI


@dataclass(frozen=True)
class SlideStepResult:
    """The sliding step test's numbers (SI seconds; oilfield where named)."""

    identification: Identification
    viscous_time_constant_s: float
    move_deg: float
    tool_face_change_deg: float
    drift_deg_per_s: float
    walk_after_move_deg: float
    wob_lbf: float
    rop_ft_per_h: float
    bit_depth_ft: float
    simulated_s: float
    valid: bool = True
    invalid_reason: str = ""

    @property
    def dead_time_s(self) -> float:
        return self.identification.dead_time_s if self.valid else math.nan

    @property
    def time_constant_s(self) -> float:
        return self.identification.time_constant_s if self.valid else math.nan

    @property
    def plant_gain(self) -> float:
        """K of the FOPDT model: tool-face change per degree of top-drive move [-]."""
        return self.tool_face_change_deg / self.move_deg if self.valid else math.nan

    def summary(self) -> dict[str, Any]:
        return {"dead_time_s": self.dead_time_s, "time_constant_s": self.time_constant_s,
                "analytical_time_constant_s": self.viscous_time_constant_s,
                "plant_gain": self.plant_gain, "method": "slide", "move_deg": self.move_deg,
                "tool_face_change_deg": self.tool_face_change_deg,
                "drift_deg_per_s": self.drift_deg_per_s,
                "walk_after_move_deg": self.walk_after_move_deg, "wob_lbf": self.wob_lbf,
                "rop_ft_per_h": self.rop_ft_per_h, "bit_depth_ft": self.bit_depth_ft,
                "settled": self.identification.settled, "valid": self.valid,
                "invalid_reason": self.invalid_reason, "simulated_s": self.simulated_s}


def slide_step_test(case: Case | str, *, rop_ft_per_h: float = 60.0, flow_gpm: float = 400.0,
                    move_deg: float = 90.0, move_rpm: float = 5.0, settle_s: float = 200.0,
                    observe_s: float = 600.0, drift_window_s: float = 50.0,
                    initial_window_s: float = 10.0, dt: float | None = None
                    ) -> SlideStepResult:
    """Slide on bottom, turn the top drive by ``move_deg`` and identify T_d, τ of the tool
    face (module docstring). The bit starts on bottom (hole depth = bit depth)."""
    case = load_case(case) if isinstance(case, str) else case
    for name, value in (("rop_ft_per_h", rop_ft_per_h), ("flow_gpm", flow_gpm),
                        ("move_deg", move_deg), ("move_rpm", move_rpm),
                        ("settle_s", settle_s), ("observe_s", observe_s)):
        if not (math.isfinite(value) and value > 0):
            raise DrillsimError(f"must be > 0, got {value}", where=name)
    move_s = move_deg / (move_rpm * 6.0)
    t_move = settle_s
    probe = ClosedLoop(case, dt=dt)
    kp = bit_damper_n_s_per_m(probe.sim.model, flow_gpm * GPM)
    bit_depth_ft = probe.sim.model.string_length_m / 0.3048
    def schedule_case(move: bool) -> Case:
        rpm = move_rpm if move else 0.0
        overrides = {
            "well.hole_depth_ft": bit_depth_ft,
            "controllers.hoist_kp": kp, "controllers.hoist_ti_s": 1.0,
            "schedule.columns": ["time_s", "rop_ft_per_h", "top_drive_rpm", "flow_gpm"],
            "schedule.rows": [[0.0, 0.0, 0.0, flow_gpm], [2.0, rop_ft_per_h, 0.0, flow_gpm],
                              [t_move, rop_ft_per_h, rpm, flow_gpm],
                              [t_move + move_s, rop_ft_per_h, 0.0, flow_gpm]],
            "solver.end_time_s": t_move + observe_s,
        }
        if dt is not None:
            overrides["solver.dt_s"] = dt
        return case.with_overrides(overrides)

    slide_case = schedule_case(move=True)
    settle = ClosedLoop(slide_case, dt=dt)
    settle.run(t_move)  # the sliding contacts just before the move
    sim = settle.sim
    prof = sim.profile()
    slipping = ~prof["node_stuck"] & (np.abs(prof["axial_velocity_m_s"]) > 1e-6)
    c_visc = float(np.sum((sim.mu_k * prof["node_normal_force_n"] * sim.radius**2
                           / np.maximum(np.abs(prof["axial_velocity_m_s"]), 1e-6))[slipping]))
    g_mod = case.value("string", "shear_modulus_psi") * PSI
    k_tors = g_mod * pipe_polar_moment(sim.model) / sim.model.string_length_m
    rows = ClosedLoop(slide_case, dt=dt).run(t_move + observe_s).rows
    reference = ClosedLoop(schedule_case(move=False), dt=dt).run(t_move + observe_s).rows
    t = np.array([r["time_s"] for r in rows])
    tf = _unwrapped_tool_face_deg(rows)
    tf_ref = _unwrapped_tool_face_deg(reference)
    y = tf - tf_ref
    window = (t > t_move - drift_window_s) & (t <= t_move)
    slope = float(np.polyfit(t[window], tf_ref[window], 1)[0])
    ident = identify_response(t, y, t_move, initial_window_s=initial_window_s)
    invalid = ""
    before = t <= t_move
    if np.max(np.abs(y[before])) > 1e-6:
        invalid = (f"the runs with and without the move differ by "
                   f"{np.max(np.abs(y[before])):.3g} deg before the move at {t_move:g} s")
    wob_lbf = np.array([[r["wob_lbf"] for r in rows], [r["wob_lbf"] for r in reference]])
    if not invalid and np.any(wob_lbf[:, t > t_move] <= 0.0):
        invalid = "the bit left the bottom after the move (an off-bottom test)"
    tail = t > t[-1] - 20.0
    return SlideStepResult(
        identification=ident, viscous_time_constant_s=c_visc / k_tors, move_deg=move_deg,
        tool_face_change_deg=float(ident.change), drift_deg_per_s=slope,
        walk_after_move_deg=float(tf_ref[-1] - np.interp(t_move, t, tf_ref)),
        wob_lbf=float(np.mean(wob_lbf[0, tail])),
        rop_ft_per_h=float(np.mean(np.array([r["rop_ft_per_h"] for r in rows])[tail])),
        bit_depth_ft=bit_depth_ft, simulated_s=float(t[-1]), valid=not invalid,
        invalid_reason=invalid)


def _unwrapped_tool_face_deg(rows: list[dict[str, float]]) -> np.ndarray:
    return np.degrees(np.unwrap(np.radians([r["tool_face_deg"] for r in rows])))


__all__ = ["SlideStepResult", "slide_step_test"]
