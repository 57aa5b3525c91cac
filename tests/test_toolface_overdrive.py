"""The shaped orienting move of ToolFaceController's predictor law (``orient_overdrive`` A,
``orient_threshold_deg``) on a pure FOPDT plant simulated here in closed form (not the
drill string), with sampled, late MWD: A = 1 is today's law bit for bit; with the right
model a 100° step enters ±15° at T_d + τ·(−ln(1 − 0.85/A)) after move 1 and stays; the net
turn is g·e; a model τ twice the plant's overshoots by the closed form's A·(1 − ((A−1)/A)^2)
− 1 of the step and still converges; state round trips mid-sequence; ToolFaceController.fmu
takes the parameters and is the Python law through fmpy."""

from __future__ import annotations

import json
import math
import sys
import textwrap
from pathlib import Path

import pytest

from drillsim.case import load_case
from drillsim.control.blocks import ToolFaceController
from drillsim.control.toolface_design import FopdtPlant, design_from_case, design_tool_face
from drillsim.errors import DrillsimError

ROOT = Path(__file__).resolve().parents[1]

# The plant: top-drive angle θ [rad] → tool face y [deg], K·e^(−T_d s)/(τ s + 1); the top
# drive turns exactly as commanded (θ integrates the speed set point), so θ is piecewise
# linear and the first-order response to it is exact per step. MWD: the tool face sampled
# every `period` s, arriving `latency` s later (NaN before the first arrival). The same
# source runs in the fmpy subprocess.
PLANT_SRC = r'''
import math
from collections import deque

def simulate(step, setpoint, *, K, td, tau, dt, n, period, latency):
    """Close the loop: step(sp, mwd, theta, dt) -> speed [rad/s]; returns rows
    (t [s], y [deg], theta [rad], u [rad/s], mwd [deg])."""
    n_d = round(td / dt)
    a = math.exp(-dt / tau)
    theta, x, u, mwd, next_sample = 0.0, 0.0, 0.0, math.nan, 0.0
    delayed = deque([0.0] * (n_d + 1))  # theta at steps k - n_d .. k
    queue, rows = [], []
    for k in range(n):
        t = (k + 1) * dt
        theta += u * dt
        delayed.append(theta)
        u0 = delayed.popleft()
        u1 = delayed[0]
        slope = (u1 - u0) / dt  # exact response to the linear piece u0 -> u1
        x = u1 - slope * tau + (x - u0 + slope * tau) * a
        y = K * math.degrees(x)
        while t >= next_sample - 1e-9:
            queue.append((next_sample + latency, y))
            next_sample += period
        while queue and t >= queue[0][0] - 1e-9:
            mwd = queue.pop(0)[1]
        u = step(setpoint(t), mwd, theta, dt)
        rows.append((t, y, theta, u, mwd))
    return rows
'''
_ns: dict = {}
exec(PLANT_SRC, _ns)  # noqa: S102 - the plant code shared with the FMU subprocess
simulate = _ns["simulate"]

K, TD, TAU = 1.0, 30.0, 150.0  # the plant (field-like: T_d 10–70 s, τ 100–200 s)
PERIOD, LATENCY, DT = 40.0, 10.0, 0.05  # MWD every 40 s, 10 s late; control step [s]
STEP_DEG, BAND_DEG = 100.0, 15.0


def controller(tau_model: float = TAU, **kw) -> ToolFaceController:
    design = design_tool_face(FopdtPlant(TD, tau_model, K), mwd_period_s=PERIOD,
                              mwd_latency_s=LATENCY)
    return ToolFaceController.from_design(design, **kw)


def run(ctl: ToolFaceController, end_s: float = 1500.0, setpoint=None, tau: float = TAU,
        watch: list | None = None):
    """The closed loop for ``end_s``; ``watch`` collects ctl.orienting per step."""
    sp = setpoint or (lambda t: STEP_DEG)

    def step(s, mwd, theta, dt):
        u = ctl.step(s, mwd, theta, dt)
        if watch is not None:
            watch.append(ctl.orienting)
        return u

    return simulate(step, sp, K=K, td=TD, tau=tau, dt=DT, n=round(end_s / DT),
                    period=PERIOD, latency=LATENCY)


def moves(rows) -> list[tuple[float, float, float]]:
    """(start, end [s], turn [deg]) of each block of nonzero commands (a command returned at
    t acts from t to the next step: the block's turn shows in the row after it)."""
    out, start, theta0 = [], None, 0.0
    for t, _, theta, u, _ in rows:
        if u != 0.0 and start is None:
            start, theta0 = t, theta
        elif u == 0.0 and start is not None:
            out.append((start, t, math.degrees(theta - theta0)))
            start = None
    return out


def into_band_s(rows, target: float = STEP_DEG, band: float = BAND_DEG) -> float:
    """When the tool face entered the band for good [s]."""
    out = [t for t, y, *_ in rows if abs(y - target) > band]
    return out[-1] if out else 0.0


def shaped_entry_fraction(a: float, error: float = STEP_DEG, band: float = BAND_DEG) -> float:
    """Closed form: τ-multiples after move 1 (+ T_d) the rising tool face of the overdriven
    move 1 (A·e) needs to enter the band (g·K = 1)."""
    return -math.log(1.0 - (1.0 - band / error) / a)


def test_closed_form_numbers():
    """The doc's numbers: A = 1 needs ln(100/15) = 1.90 τ, A = 2 0.553 τ (sequence over
    at ln 2 = 0.69 τ); the peak with the model τ r× the plant's is A·(1 − ((A−1)/A)^r)."""
    assert shaped_entry_fraction(1.0) == pytest.approx(math.log(100.0 / 15.0))
    assert shaped_entry_fraction(2.0) == pytest.approx(0.5534, abs=1e-4)
    peak = {r: 2.0 * (1.0 - 0.5 ** r) for r in (0.5, 1.0, 1.5, 2.0)}
    assert peak[1.0] == 1.0 and peak[2.0] == 1.5
    assert peak[1.5] == pytest.approx(1.2929, abs=1e-4)
    assert peak[0.5] == pytest.approx(0.5858, abs=1e-4)


def test_overdrive_1_is_todays_law_bit_for_bit():
    """A = 1 (explicit or the default) and the wait law with A = 2 give exactly the
    trajectory of a controller built without the keywords: a 100° step, then set-point
    changes of 150° and 20°."""
    def sp(t):
        return 100.0 if t < 600.0 else (250.0 if t < 1200.0 else 270.0)

    ref = run(controller(), 1800.0, sp)
    assert len(moves(ref)) >= 3
    assert run(controller(orient_overdrive=1.0, orient_threshold_deg=0.0), 1800.0, sp) == ref
    plain = design_tool_face(FopdtPlant(TD, TAU, K), mwd_period_s=PERIOD,
                             mwd_latency_s=LATENCY, law="wait")
    wait_ref = run(ToolFaceController.from_design(plain), 1800.0, sp)
    assert run(ToolFaceController.from_design(plain, orient_overdrive=2.0), 1800.0,
               sp) == wait_ref


def test_right_model_enters_band_at_the_closed_form_time_and_stays():
    """A = 2, right model: entry at t₁ + T_d + 0.553 τ (t₁ move 1's midpoint) within a
    control step or two, no overshoot, at the target from t₂ + T_d on (t₂ = t₁ + τ ln 2),
    two moves only; A = 1 needs t₁ + T_d + 1.90 τ."""
    results = {}
    for a in (1.0, 2.0, 3.0):
        watch: list[bool] = []
        rows = run(controller(orient_overdrive=a), 1500.0, watch=watch)
        mv = moves(rows)
        t1 = 0.5 * (mv[0][0] + mv[0][1])
        entry = into_band_s(rows)
        expected = t1 + TD + TAU * shaped_entry_fraction(a)
        assert entry == pytest.approx(expected, abs=2 * DT), (a, entry, expected)
        assert max(y for _, y, *_ in rows) < STEP_DEG + 0.01  # never beyond the target
        results[a] = entry
        if a == 1.0:
            assert len(mv) == 1 and not any(watch)
            continue
        assert len(mv) == 2  # move 1 and the counter-move, nothing after them
        t2 = 0.5 * (mv[1][0] + mv[1][1])
        assert t2 - t1 == pytest.approx(TAU * math.log(a / (a - 1.0)), abs=2 * DT)
        # at the target once the counter-move has come through and stays: to the counter-
        # move's timing (a control step or two: δ/τ·(A−1)·e ≈ 0.05°) and the moves' length
        arrived = [abs(y - STEP_DEG) for t, y, *_ in rows if t >= mv[1][1] + TD]
        assert max(arrived) < 0.1
        # no decision while the sequence runs: orienting from move 1 to the counter-move
        on = [t for (t, *_), w in zip(rows, watch, strict=True) if w]
        assert on[0] == pytest.approx(mv[0][0]) and on[-1] == pytest.approx(mv[1][1] + 0.5,
                                                                            abs=0.2)
    assert results[1.0] - results[2.0] > 1.3 * TAU  # 1.90 τ vs 0.553 τ


def test_net_turn_is_gain_times_error():
    """After the sequence the top drive stands g·e from where it started (g = 1 here:
    100°); the predictor holds both moves as past moves (200° and −100°)."""
    ctl = controller(orient_overdrive=2.0)
    assert ctl.gain * K == pytest.approx(1.0)
    rows = run(ctl, 600.0)
    mv = moves(rows)
    assert mv[0][2] == pytest.approx(2.0 * ctl.gain * STEP_DEG, abs=1e-9)
    assert mv[1][2] == pytest.approx(-ctl.gain * STEP_DEG, abs=1e-9)
    assert math.degrees(rows[-1][2]) == pytest.approx(ctl.gain * STEP_DEG, abs=1e-9)
    assert [round(math.degrees(a), 6) for _, a in ctl.get_state()["pending"]] == [200.0,
                                                                                  -100.0]


def test_model_tau_twice_the_plants_overshoots_as_the_closed_form_and_converges():
    """Model τ = 2 τ: the counter-move comes late (2 τ ln 2), the tool face peaks at
    A·(1 − 0.25) = 1.5 of the step (50° over); the predictor's ordinary moves (no second
    shaped sequence on the residual) then bring it into ±15° for good, sooner than the
    sequence alone would (t₁ + T_d + (2 ln 2 + ln(0.5/0.15)) τ) and sooner than A = 1 with
    the same model."""
    watch: list[bool] = []
    rows = run(controller(2.0 * TAU, orient_overdrive=2.0), 2500.0, watch=watch)
    peak = max(y for _, y, *_ in rows)
    assert peak == pytest.approx(STEP_DEG * 2.0 * (1.0 - 0.25), abs=0.5)
    mv = moves(rows)
    t1 = 0.5 * (mv[0][0] + mv[0][1])
    entry = into_band_s(rows)
    alone = t1 + TD + TAU * (2.0 * math.log(2.0) + math.log(0.5 / 0.15))
    assert entry < alone
    assert abs(rows[-1][1] - STEP_DEG) <= 5.0 + 0.1  # within the deadband at the end
    starts = sum(1 for a, b in zip([False, *watch], watch, strict=False) if b and not a)
    assert starts == 1  # the residual is corrected by ordinary moves
    unshaped = run(controller(2.0 * TAU), 2500.0)
    assert entry < into_band_s(unshaped)


def test_not_shaped_below_threshold_short_tau_or_zero_tau():
    """|e| ≤ threshold, τ·ln(A/(A−1)) shorter than move 1, or τ = 0: an ordinary move."""
    ref = run(controller(), 800.0, lambda t: 25.0)
    assert run(controller(orient_overdrive=2.0), 800.0, lambda t: 25.0) == ref
    assert run(controller(orient_overdrive=2.0, orient_threshold_deg=10.0), 800.0,
               lambda t: 25.0) != ref
    fast = ToolFaceController(1.0, 3.0, gain=1.0, predictor=True, orient_overdrive=2.0)
    assert fast.orient_delay_s(math.radians(200.0)) == 0.0  # 2.1 s < 4.3 s + 0.5 s
    assert fast.orient_delay_s(math.radians(10.0)) == pytest.approx(3.0 * math.log(2.0))
    assert ToolFaceController(1.0, 0.0, predictor=True, orient_overdrive=2.0
                              ).orient_delay_s(0.1) == 0.0
    assert ToolFaceController(1.0, 100.0, predictor=False, orient_overdrive=2.0
                              ).orient_delay_s(0.1) == 0.0


def test_state_round_trip_mid_sequence_retune_and_abandon():
    """get_state/set_state (through JSON) in move 1, in the wait and in the counter-move
    continue identically; a retune in the wait keeps the counter-move's angle and time; a
    set point switched off abandons the sequence (no counter-move)."""
    ref_ctl = controller(orient_overdrive=2.0)
    ref = run(ref_ctl, 700.0)
    n = len(ref)
    mv = moves(ref)
    for t_cut in (mv[0][0] + 1.0, 100.0, mv[1][0] + 0.5):
        k_cut = round(t_cut / DT)
        box = {"ctl": controller(orient_overdrive=2.0), "k": 0}

        def step(s, mwd, theta, dt, box=box, k_cut=k_cut):
            box["k"] += 1
            if box["k"] == k_cut:  # swap in a fresh controller with the state (via JSON)
                assert box["ctl"].orienting
                blob = json.dumps(box["ctl"].get_state())  # NaN / inf as JSON allows
                box["ctl"] = controller(orient_overdrive=2.0)
                box["ctl"].set_state(json.loads(blob))
            return box["ctl"].step(s, mwd, theta, dt)

        rows = simulate(step, lambda t: STEP_DEG, K=K, td=TD, tau=TAU, dt=DT, n=n,
                        period=PERIOD, latency=LATENCY)
        assert box["ctl"].get_state()["orient"] == 0.0
        assert rows == ref, t_cut
    # a retune while waiting for the counter-move: its angle and start stay
    ctl = controller(orient_overdrive=2.0)
    count = [0]

    def retuned(s, mwd, theta, dt):
        count[0] += 1
        if count[0] == round(100.0 / DT):
            assert ctl.get_state()["orient"] == 2.0
            ctl.retune(0.8, 20.0, 90.0)
        return ctl.step(s, mwd, theta, dt)

    rows = simulate(retuned, lambda t: STEP_DEG, K=K, td=TD, tau=TAU, dt=DT, n=n,
                    period=PERIOD, latency=LATENCY)
    assert moves(rows)[:2] == mv[:2] and ctl.retunes == 1
    # switched off during the wait: no counter-move
    ctl = controller(orient_overdrive=2.0)
    rows = simulate(lambda s, m, th, dt: ctl.step(s, m, th, dt), lambda t: STEP_DEG
                    if t < 100.0 else math.nan, K=K, td=TD, tau=TAU, dt=DT, n=n,
                    period=PERIOD, latency=LATENCY)
    assert moves(rows) == mv[:1] and not ctl.orienting
    # an old state without the orienting keys restores as "no sequence"
    old = {k: v for k, v in ref_ctl.get_state().items() if not k.startswith("orient")}
    ctl = controller(orient_overdrive=2.0)
    ctl.set_state(old)
    assert ctl.get_state()["orient"] == 0.0 and math.isnan(ctl.get_state()["orient_sp"])


def test_validation_and_the_case_keys():
    """Bad keywords: DrillsimError naming the keyword; the case keys reach the controller
    through design_from_case / from_design and a retune keeps them."""
    for kw, bad in (("orient_overdrive", 0.5), ("orient_overdrive", math.nan),
                    ("orient_threshold_deg", -1.0), ("orient_threshold_deg", math.inf)):
        with pytest.raises(DrillsimError) as err:
            ToolFaceController(10.0, 100.0, predictor=True, **{kw: bad})
        assert kw in str(err.value) or err.value.where == kw
    case = load_case("slide_lateral").with_overrides({
        "controllers.tool_face_dead_time_s": TD, "controllers.tool_face_time_constant_s": TAU,
        "controllers.tool_face_orient_overdrive": 2.0,
        "controllers.tool_face_orient_threshold_deg": 45.0})
    design = design_from_case(case)
    ctl = ToolFaceController.from_design(design)
    assert (ctl.orient_overdrive, ctl.orient_threshold_deg) == (2.0, 45.0)
    ctl.retune(1.0, 20.0, 120.0)
    assert (ctl.orient_overdrive, ctl.design.orient_overdrive) == (2.0, 2.0)
    with pytest.raises(DrillsimError, match="tool_face_orient_overdrive"):
        case.with_overrides({"controllers.tool_face_orient_overdrive": 0.5})
    assert load_case("slide_lateral").values["controllers"]["tool_face_orient_overdrive"] == 1.0


# --------------------------------------------------------------------------- the FMU

FMU_PARAMS = {"dead_time": 4.0, "time_constant": 20.0, "plant_gain": 1.0,
              "mwd_update_period": 5.0, "mwd_latency": 1.0, "orient_overdrive": 2.0,
              "orient_threshold": 30.0}
FMU_RUN = {"K": 1.0, "td": 4.0, "tau": 20.0, "dt": 0.1, "n": 900, "period": 5.0,
           "latency": 1.0}


def _fmu_reference() -> ToolFaceController:
    """The law as ToolFaceController.fmu builds it from FMU_PARAMS."""
    design = design_tool_face(FopdtPlant(4.0, 20.0, 1.0), mwd_period_s=5.0, mwd_latency_s=1.0,
                              phase_margin_deg=60.0)
    return ToolFaceController.from_design(design, max_corrections=2, mwd_latency_s=1.0,
                                          orient_overdrive=2.0, orient_threshold_deg=30.0)


@pytest.fixture(scope="module")
def tool_face_fmu(tmp_path_factory) -> Path:
    """ToolFaceController.fmu alone, built as build_fmu.py builds its pythonfmu blocks."""
    import sys
    import tempfile

    from fmpy.validation import validate_fmu
    from pythonfmu.builder import FmuBuilder

    sys.path.insert(0, str(ROOT))
    try:
        import build_fmu as bf
    finally:
        sys.path.remove(str(ROOT))
    out = tmp_path_factory.mktemp("overdrive_fmu")
    with tempfile.TemporaryDirectory() as tmp:
        files = bf._stage(Path(tmp), {"ToolFaceController": {}})
        path = Path(FmuBuilder.build_FMU(bf.SLAVES["ToolFaceController"], dest=out,
                                         project_files=files, **bf.FMI_OPTIONS))
        bf._rewrite_model_description("ToolFaceController", path)
    assert validate_fmu(str(path)) == []
    return path


def test_fmu_takes_the_parameters_and_is_the_python_law(tool_face_fmu, tmp_path):
    """Through fmpy on the FOPDT loop: the outputs equal the Python class bit for bit, the
    parameters read back with their units, and a state serialized mid-sequence and restored
    replays the rest identically."""
    from fmpy import read_model_description
    from test_fmu import run_fmu_script

    md = {v.name: v for v in read_model_description(str(tool_face_fmu)).modelVariables}
    assert md["orient_overdrive"].causality == "parameter"
    assert md["orient_overdrive"].variability == "fixed"
    assert float(md["orient_overdrive"].start) == 1.0
    assert md["orient_threshold"].unit == "deg" and float(md["orient_threshold"].start) == 30.0
    assert md["orient_overdrive"].unit == "1"

    k_save, k_back = 150, 400  # in the wait for the counter-move; a replay from k_save
    code = PLANT_SRC + textwrap.dedent(f"""
        params, run_kw = {json.dumps(FMU_PARAMS)}, {json.dumps(FMU_RUN)}
        f = Fmu({str(tool_face_fmu)!r}, params, name="tf")
        saved, count = {{}}, [0]

        def step(sp, mwd, theta, dt):
            count[0] += 1
            f.set("tool_face_setpoint", sp)
            f.set("tool_face_mwd", mwd)
            f.set("top_drive_angle", theta)
            f.s.doStep(f.t, dt)
            f.t += dt
            if count[0] == {k_save}:
                saved["blob"] = f.s.serializeFMUstate(f.s.getFMUstate())
                saved["t"] = f.t
            return f.get("top_drive_speed_setpoint")

        rows = simulate(step, lambda t: 100.0, **run_kw)
        f.s.setFMUstate(f.s.deSerializeFMUstate(saved["blob"]))
        f.t = saved["t"]
        replay = []
        for t, y, theta, u, mwd in rows[{k_save}:{k_back}]:
            f.set("tool_face_setpoint", 100.0)
            f.set("tool_face_mwd", mwd)
            f.set("top_drive_angle", theta)
            f.s.doStep(f.t, run_kw["dt"])
            f.t += run_kw["dt"]
            replay.append(f.get("top_drive_speed_setpoint"))
        result({{"u": [r[3] for r in rows], "replay": replay}})
    """)
    res = run_fmu_script(code, tmp_path)
    law = _fmu_reference()
    ref = simulate(lambda s, m, th, dt: law.step(s, m, th, dt), lambda t: 100.0, **FMU_RUN)
    u_ref = [r[3] for r in ref]
    assert len(moves(ref)) >= 2 and res["u"] == u_ref  # bit for bit
    plain = ToolFaceController.from_design(law.design, orient_overdrive=1.0)
    assert [r[3] for r in simulate(lambda s, m, th, dt: plain.step(s, m, th, dt),
                                   lambda t: 100.0, **FMU_RUN)] != u_ref  # it did shape
    # the replay from the serialized state, fed the original run's inputs: its commands
    assert res["replay"] == u_ref[k_save:k_back]


def test_build_fmu_defaults_carry_the_cases_orient_keys(tmp_path):
    """``build_fmu.py --case`` bakes the case's shaped-move keys into ToolFaceController's
    defaults, as it does its law and MWD timing."""
    sys.path.insert(0, str(ROOT))
    try:
        import build_fmu as bf
    finally:
        sys.path.remove(str(ROOT))
    case = tmp_path / "shaped.toml"
    text = (ROOT / "fmu_src" / "drillsim" / "examples" / "cases"
            / "drill_lateral_autotune.toml").read_text(encoding="utf-8")
    case.write_text(text.replace("tool_face_orient_overdrive = 1",
                                 "tool_face_orient_overdrive = 2.5\n"
                                 "tool_face_orient_threshold_deg = 45"), encoding="utf-8")
    tool_face = bf.default_parameters(str(case))["ToolFaceController"]
    assert (tool_face["orient_overdrive"], tool_face["orient_threshold"]) == (2.5, 45.0)
    plain = bf.default_parameters("appalachia")["ToolFaceController"]
    assert (plain["orient_overdrive"], plain["orient_threshold"]) == (1.0, 30.0)
