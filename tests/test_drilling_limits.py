"""The autodriller's WOB and motor-ΔP limits (``control.blocks.DrillingLimits``): the law, its
state, and the stall guard in closed loop against the motor's power curve."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from drillsim.case import parse_case
from drillsim.control.blocks import DrillingLimits, limit_gains, tune_rigid_body_pi
from drillsim.control.runner import ClosedLoop
from drillsim.control.tuning import axial_stiffness_n_per_m, tune_limits
from drillsim.errors import DrillsimError
from drillsim.physics.model import build_model
from drillsim.units import FT_PER_H, FTLBF, IN, LBF, PSI, RPM

KP, TI = 2.0e-6, 5.0  # m/s per N, s


def test_below_the_limits_the_set_point_passes_and_nothing_winds_up() -> None:
    lim = DrillingLimits(max_wob_n=1.0e5, kp_m_s_per_n=KP, ti_s=TI)
    for _ in range(100):
        assert lim.step(0.01, 9.0e4, 0.0, 0.1) == 0.01
    assert lim.binding == "" and lim.get_state() == {"integral_m_s": math.inf}


def test_beyond_a_limit_pi_on_the_margin_then_back_to_the_set_point() -> None:
    lim = DrillingLimits(max_wob_n=1.0e5, kp_m_s_per_n=KP, ti_s=TI)
    v_set, dt = 0.01, 0.1
    e = 1.0e5 - 1.2e5  # 20 kN over
    v1 = lim.step(v_set, 1.2e5, 0.0, dt)
    assert lim.binding == "wob"
    assert v1 == pytest.approx(v_set + KP * e * (1 + dt / TI), rel=1e-12)
    v2 = lim.step(v_set, 1.2e5, 0.0, dt)  # the integral goes on: no offset at the limit
    assert v2 == pytest.approx(v_set + KP * e * (1 + 2 * dt / TI), rel=1e-12)
    # under the limit again: the integral recovers, then tracking (inf) resumes
    for _ in range(2000):
        v = lim.step(v_set, 9.0e4, 0.0, dt)
    assert v == v_set and lim.binding == "" and lim.integral_m_s == math.inf


def test_the_tighter_limit_binds_and_the_pressure_counts_in_wob_terms() -> None:
    per_pa = 0.02  # N of WOB per Pa of ΔP
    lim = DrillingLimits(max_wob_n=1.0e5, max_differential_pa=4.0e6, kp_m_s_per_n=KP,
                         ti_s=TI, wob_per_pa=per_pa)
    v = lim.step(0.0, 1.01e5, 4.5e6, 0.1)  # ΔP 0.5 MPa over (10 kN) beats WOB 1 kN over
    assert lim.binding == "differential_pressure"
    assert v == pytest.approx(KP * (-0.5e6 * per_pa) * (1 + 0.1 / TI), rel=1e-12)
    lim.reset()
    lim.step(0.0, 1.2e5, 4.1e6, 0.1)  # now the WOB's 20 kN beats ΔP's 2 kN
    assert lim.binding == "wob"


def test_state_round_trip_and_bad_values() -> None:
    a = DrillingLimits(max_wob_n=1.0e5, kp_m_s_per_n=KP, ti_s=TI)
    b = DrillingLimits(max_wob_n=1.0e5, kp_m_s_per_n=KP, ti_s=TI)
    for _ in range(5):
        a.step(0.01, 1.3e5, 0.0, 0.1)
    b.set_state(a.get_state())
    assert b.step(0.01, 1.1e5, 0.0, 0.1) == a.step(0.01, 1.1e5, 0.0, 0.1)
    for kwargs in ({"max_wob_n": 0.0}, {"max_differential_pa": -1.0}, {"ti_s": 0.0},
                   {"kp_m_s_per_n": math.nan}, {"wob_per_pa": math.inf}):
        with pytest.raises(DrillsimError):
            DrillingLimits(**kwargs)
    with pytest.raises(DrillsimError, match="wob"):
        a.step(0.01, math.nan, 0.0, 0.1)
    with pytest.raises(DrillsimError):
        a.set_state({"integral_m_s": math.nan})


def test_gains_are_pole_placement_on_the_string_stiffness() -> None:
    """The stalled bit's plant W/v = k/s is the rigid body 1/(M s) with M = 1/k."""
    assert limit_gains(4.0e5, 0.2) == tune_rigid_body_pi(1 / 4.0e5, 0.2)
    case = parse_case(_case(200.0, 200.0))
    model = build_model(case)
    e_mod = case.values["string"]["youngs_modulus_psi"] * PSI
    lengths, areas = model.mesh.elem_length_m, model.mesh.elem_area_m2
    assert axial_stiffness_n_per_m(model) == pytest.approx(
        1 / sum(L / (e_mod * a) for L, a in zip(lengths, areas, strict=True)), rel=1e-12)
    tn = tune_limits(model)
    assert (tn.kp_m_s_per_n, tn.ti_s) == limit_gains(axial_stiffness_n_per_m(model), 0.2)
    with pytest.raises(DrillsimError, match="needs a \\[motor\\]"):
        tune_limits(build_model(parse_case({
            "well": {"survey": "vertical"}, "string": {"components": "string1_dp_motor"},
            "controllers": {"max_motor_differential_psi": 300}})))


# --------------------------------------------------------------------------- closed loop
# String #1 on bottom in the vertical hole, the default motor at 400 gpm (stall 999 psi,
# the most power at half of it, ≈ 115 ft/h), the top drive held at 0 rpm.

MU_B, CSF, D_BIT = 1.2, 10000.0 * PSI, 9.88 * IN
A_BIT = math.pi * D_BIT**2 / 4.0
I_M = 7.0 / 8.0
K_I = I_M * (1.0 + I_M) / (2.0 - I_M) ** 2
TORQUE_PER_PSI = 0.01 * K_I * 5.0**2 * 10.0 * 0.8 * FTLBF  # N·m per psi
STALL_PSI = 270.0 * 3.7
NO_LOAD = 230.98 * 400.0 / (0.79 * K_I * 10.0 * 5.0**2) * RPM  # rad/s at 400 gpm
END_S = 400.0


def _case(rop_ft_h: float, limit_psi: float | None) -> dict:
    ctl: dict = {"hoist_kp": 1.0e6, "hoist_ti_s": 1.0}  # the bit damper (test_physics)
    if limit_psi is not None:
        ctl["max_motor_differential_psi"] = limit_psi
    return {"well": {"survey": "vertical"}, "string": {"components": "string1_dp_motor"},
            "motor": {}, "controllers": ctl,
            "schedule": {"columns": ["time_s", "rop_ft_per_h", "top_drive_rpm", "flow_gpm"],
                         "rows": [[0, rop_ft_h, 0, 400]]},
            "solver": {"dt_s": 0.01, "control_interval_s": 0.01, "output_interval_s": 0.1,
                       "end_time_s": END_S}}


@functools.cache
def _run(rop_ft_h: float, limit_psi: float | None) -> dict[str, np.ndarray]:
    rows = ClosedLoop(parse_case(_case(rop_ft_h, limit_psi))).run().rows
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def test_the_limit_leaves_a_run_below_it_untouched() -> None:
    """60 ft/h needs ≈ 154 psi: with a 200 psi limit the run is the same, bit for bit."""
    guarded, free = _run(60.0, 200.0), _run(60.0, None)
    assert np.nanmax(guarded["motor_dp_psi"]) < 200.0
    for k in ("wob_lbf", "rop_ft_per_h", "hook_input_lbf", "motor_dp_psi"):
        np.testing.assert_array_equal(guarded[k], free[k])


def test_without_the_guard_a_set_point_beyond_the_motor_stalls_it() -> None:
    d = _run(200.0, None)
    last = d["time_s"] > END_S - 50.0
    assert np.all(d["motor_dp_psi"][last] >= STALL_PSI - 1e-6)
    assert np.max(np.abs(d["bit_rpm"][last])) < 1.0
    assert np.min(d["wob_lbf"][last]) > 1.0e5  # the block goes on slacking off


def test_the_stall_guard_holds_the_limit_on_the_power_curve() -> None:
    """200 ft/h asked, 200 psi allowed: the guard holds ΔP at 200 psi and the bit drills what
    the motor gives there, ROP = ω·T/(A_b·CSF) with T = 200 psi of torque and
    ω = N_m(Q)(1 − ΔP/ΔP_stall) (energy balance, the set point plays no part)."""
    d = _run(200.0, 200.0)
    last = d["time_s"] > END_S - 50.0
    torque = TORQUE_PER_PSI * 200.0
    omega = NO_LOAD * (1.0 - 200.0 / STALL_PSI)
    rop = omega * torque / (A_BIT * CSF) / FT_PER_H
    assert np.mean(d["motor_dp_psi"][last]) == pytest.approx(200.0, rel=0.01)
    assert np.max(np.abs(d["motor_dp_psi"][last] - 200.0)) < 0.05 * 200.0
    assert np.mean(d["bit_rpm"][last]) * RPM == pytest.approx(omega, rel=0.02)
    assert np.mean(d["rop_ft_per_h"][last]) == pytest.approx(rop, rel=0.02)
    assert np.mean(d["wob_lbf"][last]) == pytest.approx(
        3.0 * torque / (MU_B * D_BIT) / LBF, rel=0.02)
