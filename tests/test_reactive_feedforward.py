"""The tool-face predictor's reactive-torque feedforward (``ToolFaceController``,
``reactive_gain_deg_per_pa``): the gain against the string's torsional compliance on the
simulator, the model's prediction in closed form, and the loop on an FOPDT plant with a
reactive-torque disturbance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drillsim.case import parse_case
from drillsim.control.blocks import ToolFaceController, wrap_angle_deg
from drillsim.control.runner import ClosedLoop
from drillsim.control.toolface_design import FopdtPlant, design_tool_face
from drillsim.control.tuning import reactive_gain_deg_per_pa
from drillsim.physics.model import build_model
from drillsim.physics.telemetry import MwdTelemetry
from drillsim.units import PSI

K_R = -0.1 / PSI  # deg per Pa: 0.1° left per psi
TAU, TD, LATENCY = 100.0, 20.0, 5.0


def _controller(k_r: float, **kw) -> ToolFaceController:
    design = design_tool_face(FopdtPlant(TD, TAU, 1.0), mwd_period_s=20.0,
                              mwd_latency_s=LATENCY)
    return ToolFaceController.from_design(design, reactive_gain_deg_per_pa=k_r, **kw)


def test_the_gain_is_the_string_compliance_times_the_motor_torque() -> None:
    """K_r = −c_T·Σ L/(G·J) in degrees; 0 without a motor."""
    case = parse_case({"well": {"survey": "vertical"},
                       "string": {"components": "string1_dp_motor"}, "motor": {}})
    model = build_model(case)
    g = case.values["string"]["shear_modulus_psi"] * PSI
    compliance = sum(L / (g * j) for L, j in zip(model.mesh.elem_length_m,
                                                 model.mesh.elem_polar_m4, strict=True))
    assert reactive_gain_deg_per_pa(model) == pytest.approx(
        -math.degrees(model.motor.torque_per_pa * compliance), rel=1e-12)
    no_motor = parse_case({"well": {"survey": "vertical"},
                           "string": {"components": "string1_dp_motor"}})
    assert reactive_gain_deg_per_pa(build_model(no_motor)) == 0.0


def test_the_simulated_string_turns_the_tool_face_by_k_r_times_the_pressure() -> None:
    """String #1 drilling at 60 ft/h in the vertical hole, the top drive held by its PI: the
    tool face has turned left by K_r·ΔP against the top drive (the twist, 30 s mean: the
    frictionless string rings) once drilling is steady."""
    case = parse_case({
        "well": {"survey": "vertical"}, "string": {"components": "string1_dp_motor"},
        "motor": {}, "controllers": {"hoist_kp": 1.0e6, "hoist_ti_s": 1.0},
        "schedule": {"columns": ["time_s", "rop_ft_per_h", "top_drive_rpm", "flow_gpm"],
                     "rows": [[0, 60, 0, 400]]},
        "solver": {"dt_s": 0.01, "output_interval_s": 0.1, "end_time_s": 120.0}})
    loop = ClosedLoop(case)
    rows = loop.run().rows
    t = np.array([r["time_s"] for r in rows])
    tf = np.degrees(np.unwrap(np.radians([r["tool_face_deg"] for r in rows])))
    last = t > t[-1] - 30.0
    top = math.degrees(loop.sim.outputs()["top_drive_angle"])  # held: a fraction of a degree
    twist = float(np.mean(tf[last])) - tf[0] - top
    dp = float(np.mean([r["motor_dp_psi"] for r, keep in zip(rows, last, strict=True) if keep]))
    expected = reactive_gain_deg_per_pa(loop.sim.model) * dp * PSI
    assert expected < -5.0  # a real twist
    assert twist == pytest.approx(expected, rel=0.03)


def test_the_model_predicts_what_the_pressure_is_still_to_bring() -> None:
    """ΔP constant from t = 0, no moves: r(t) = K_r·ΔP·(1 − e^(−t/τ)); at a sample taken at
    t_s = t − latency the predictor expects K_r·ΔP·e^(−t_s/τ) more."""
    ctl = _controller(K_R)
    dp, dt = 300.0 * PSI, 0.01
    for _ in range(6000):  # 60 s
        ctl.step(math.nan, math.nan, 0.0, dt, motor_differential_pa=dp)
    t = 60.0
    assert ctl.get_state()["reactive"] == pytest.approx(K_R * dp * (1 - math.exp(-t / TAU)),
                                                        rel=1e-9)
    ctl._s["sample_time"] = t - LATENCY
    assert ctl.reactive_pending_deg() == pytest.approx(
        K_R * dp * math.exp(-(t - LATENCY) / TAU), rel=1e-6)


def test_off_it_changes_nothing_and_the_state_round_trips() -> None:
    on, off, plain = _controller(K_R), _controller(0.0), _controller(0.0)
    for k in range(3000):
        dp = 200.0 * PSI if k > 500 else 0.0
        mwd = 10.0 if k < 1500 else 30.0
        a = off.step(60.0, mwd, 0.0, 0.01, motor_differential_pa=dp)
        b = plain.step(60.0, mwd, 0.0, 0.01)
        assert a == b
        on.step(60.0, mwd, 0.0, 0.01, motor_differential_pa=dp)
    copy = _controller(K_R)
    copy.set_state(on.get_state())
    assert copy.get_state() == on.get_state()
    assert copy.reactive_pending_deg() == on.reactive_pending_deg() != 0.0
    on.release_twist()
    assert on.get_state()["reactive"] == 0.0 and on.reactive_pending_deg() == 0.0


def _loop(k_r: float) -> np.ndarray:
    """An FOPDT tool face (K 1, T_d 20 s, τ 100 s on the top-drive angle) plus the reactive
    walk, a lag of τ on K_r·ΔP (the plant's truth = the controller's model), ΔP stepping to
    300 psi at 10 s; set point = the initial tool face, MWD every 20 s, 5 s late. Returns
    the tool-face error every 0.1 s over 800 s."""
    ctl, mwd = _controller(k_r), MwdTelemetry(20.0, LATENCY, initial_deg=0.0)
    dt, n = 0.1, 8000
    delay = round(TD / dt)
    theta = np.zeros(n + delay + 1)  # top-drive angle history [deg]
    follow = reactive = 0.0
    err = np.empty(n)
    a = math.exp(-dt / TAU)
    for k in range(n):
        t = k * dt
        dp = 300.0 * PSI if t >= 10.0 else 0.0
        follow = theta[k] + (follow - theta[k]) * a  # theta[k] is the angle T_d ago
        reactive = K_R * dp + (reactive - K_R * dp) * a
        tool_face = follow + reactive
        err[k] = wrap_angle_deg(tool_face - 0.0)
        shown = mwd.step(t, tool_face % 360.0)
        speed = ctl.step(0.0, shown, math.radians(theta[k + delay]), dt,
                         new_sample=mwd.new_sample, motor_differential_pa=dp)
        theta[k + delay + 1] = theta[k + delay] + math.degrees(speed) * dt
    return err


def test_feedforward_holds_the_tool_face_against_the_reactive_walk() -> None:
    """The reactive walk is 30° left. Without the feedforward the loop sees it only through
    the MWD, T_d and τ late: the error peaks at more than half the walk (16° here) and the
    loop stops within its 5° deadband. With it the predictor turns right at the first
    sample after the pressure rose: a third of that peak (5.6°), and with a right model
    nothing left over (under 1°)."""
    free, fed = _loop(0.0), _loop(K_R)
    assert np.min(free) < -15.0
    assert np.max(np.abs(fed)) < 0.5 * np.max(np.abs(free))
    assert np.std(fed) < 0.5 * np.std(free)
    assert np.max(np.abs(fed[-1000:])) < 1.0
