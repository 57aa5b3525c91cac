"""The lateral drilled stand by stand with the tool-face controller tuned while drilling
(drillsim.autotune.lateral), shortened to two short stands: the friction estimator learns at
the connection, the tuner publishes, the one controller is retuned in place, the slide KPIs
are computed; the tuned-once variant keeps its first values; the bundled case validates and
runs through ``drillsim run``.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from drillsim.autotune.lateral import LateralLoop, LateralPlan, TunerSource, stand_schedule
from drillsim.autotune.tuner import ToolFaceTuner, TunerSettings
from drillsim.case import load_case
from drillsim.errors import DrillsimError

CASE = Path(__file__).resolve().parents[1] / "fmu_src" / "drillsim" / "examples" / "cases" \
    / "drill_lateral_autotune.toml"
#: two short stands (20 ft, 6 ft slid), so that the test stays short
SHORT = {"autotune.stands": 2, "autotune.stand_length_ft": 20.0,
         "autotune.slide_length_ft": 6.0, "autotune.pick_up_ft": 10.0,
         "autotune.off_bottom_rotate_s": 25.0, "autotune.setpoint_delay_s": 30.0}


def _tuner(plan: LateralPlan) -> ToolFaceTuner:
    return ToolFaceTuner("appalachia_slide", TunerSettings(
        prior_mu_open=plan.prior_friction_open_hole,
        default_rop_m_s=plan.slide_rop_ft_per_h * 0.3048 / 3600.0))


@pytest.fixture(scope="module")
def short_case():
    return load_case("drill_lateral_autotune").with_overrides(SHORT)


@pytest.fixture(scope="module")
def auto_run(short_case):
    plan = LateralPlan.from_case(short_case)
    source = TunerSource(_tuner(plan))
    loop = LateralLoop(short_case, source, plan=plan)
    return loop, loop.run(), plan


def test_bundled_case_validates():
    """The case parses, the plan is the documented lateral (22 stands of 91 ft from 6,000 ft,
    2,002 ft), the stand's phases are in order and the truth is 0.25 → 0.32 → 0.40."""
    case = load_case("drill_lateral_autotune")
    plan = LateralPlan.from_case(case)
    assert plan.method == "auto" and plan.stands == 22
    assert plan.end_hole_depth_ft - plan.start_hole_depth_ft == pytest.approx(2002.0)
    rows, t = stand_schedule(plan, 60.0)
    times = [r[0] for r in rows]
    assert times == sorted(times) and t.tag_s < t.setpoint_s < t.rotate_drill_s < t.end_s
    assert [r[4] for r in rows if not math.isnan(r[4])] == [60.0]  # one set point, the slide
    from drillsim.autotune.lateral import true_friction

    assert [true_friction(case, md) for md in (6100, 6900, 7500)] == [0.25, 0.32, 0.40]


@pytest.mark.parametrize("key, value, rule", [
    ("autotune.method", "magic", "unknown method"),
    ("autotune.stands", 0, ">= 1"),
    ("autotune.slide_length_ft", 95.0, "shorter than"),
    ("autotune.tool_face_targets_deg", [], "non-empty"),
])
def test_bad_autotune_keys_name_the_key(key, value, rule):
    with pytest.raises(DrillsimError) as err:
        LateralPlan.from_case(load_case("drill_lateral_autotune").with_overrides({key: value}))
    assert key in str(err.value) and rule in str(err.value)


def test_estimator_learns_at_the_connection_and_the_controller_is_retuned(auto_run):
    """Stand 0: the connection's pick-up, rotation and slack-off move the estimate off the
    prior (0.1 / 0.3) before the slide, with a smaller σ; the tuner publishes from the map
    and the lateral's one controller is retuned to exactly the published (K, T_d, τ); the
    slide's KPIs are numbers and the hole got deeper by about the stand."""
    loop, res, plan = auto_run
    r0, r1 = res.records
    assert res.estimator.estimate().updates > 10
    assert r0.mu_open != plan.prior_friction_open_hole and r0.mu_open_sd < 0.1
    assert r0.mu_cased != plan.prior_friction_cased
    assert abs(r1.mu_open - 0.25) <= 0.05  # the truth there (a short stand: loose)
    assert r0.retuned and r0.notes["published"] and r0.notes["source"] == "map"
    ctl = loop.controller
    assert ctl.retunes >= 1
    assert (ctl.plant_gain, ctl.dead_time_s, ctl.time_constant_s) == (
        r1.plant_gain, r1.dead_time_s, r1.time_constant_s)
    # the first publication is the map's value at the hole depth, ROP and estimate
    expect, _ = loop.source.tuner.table.lookup(r0.slide_bit_depth_ft, plan.slide_rop_ft_per_h,
                                               r0.notes["mu_open"])
    assert r0.time_constant_s == pytest.approx(r0.notes["candidate_time_constant_s"])
    assert r0.time_constant_s == pytest.approx(expect["time_constant_s"], rel=1e-3)
    for r in res.records:
        k = r.kpis
        assert k["sliding_time_s"] > 100 and k["slide_footage_ft"] > 2
        assert math.isfinite(k["tool_face_error_std_deg"])
        assert 0 <= k["within_15_deg_pct"] <= 100
        assert r.hole_end_ft - r.hole_start_ft == pytest.approx(plan.stand_length_ft, abs=1.0)
    assert res.records[1].hole_start_ft == res.records[0].hole_end_ft


def test_tuned_once_keeps_its_first_values_from_a_test_on_the_estimated_profile(short_case):
    """The ``once`` variant retunes at the first stand only: the second stand's slide runs on
    the first stand's (K, T_d, τ). Those come from the tuner's slide test on the updated
    model (inline, as the study's): the test gets the estimator's open-hole zones in ft —
    not the plant's friction intervals — and its level (here 1.3 × the map's τ) is used."""
    plan = LateralPlan.from_case(short_case)
    calls = []

    def recording_test(case, md_ft, rop, mu_open, mu_cased, dt_s, observe_s, **kw):
        calls.append({"md_ft": md_ft, "mu_open": mu_open, "mu_cased": mu_cased, **kw})
        at, _ = tuner.table.lookup(md_ft, rop, mu_open)
        return {"md_ft": md_ft, "rop_ft_per_h_set": rop, "mu_open": mu_open, "valid": True,
                "dead_time_s": at["dead_time_s"], "time_constant_s": 1.3
                * at["time_constant_s"], "plant_gain": at["plant_gain"]}

    tuner = ToolFaceTuner("appalachia_slide", TunerSettings(
        prior_mu_open=plan.prior_friction_open_hole, background="inline",
        default_rop_m_s=plan.slide_rop_ft_per_h * 0.3048 / 3600.0), case=short_case,
        test_function=recording_test)
    loop = LateralLoop(short_case, TunerSource(tuner, once=True, profile=True), plan=plan)
    res = loop.run()
    r0, r1 = res.records
    assert r0.retuned and not r1.retuned
    assert (r1.plant_gain, r1.dead_time_s, r1.time_constant_s) == (
        r0.plant_gain, r0.dead_time_s, r0.time_constant_s)
    assert loop.controller.retunes == 1
    assert len(calls) == 1 and r0.notes["source"] == "map+test"
    zones = calls[0]["open_hole_intervals"]
    assert zones and zones[0][0] == pytest.approx(5000.0)  # from the shoe down
    assert all(0.1 < mu < 0.5 for _, _, mu in zones)
    assert zones != short_case.value("friction", "intervals")
    assert calls[0]["mu_cased"] == pytest.approx(r0.mu_cased)
    expect, _ = tuner.table.lookup(r0.slide_bit_depth_ft, plan.slide_rop_ft_per_h,
                                   r0.notes["mu_open"])
    assert r0.time_constant_s == pytest.approx(1.3 * expect["time_constant_s"], rel=1e-3)


def test_drillsim_run_drills_the_lateral(tmp_path):
    """``drillsim run`` on a case with ``autotune.enabled``: one row per stand with the KPIs
    and the friction estimate, the 1 s trace beside it; ``--end-time`` is refused (exit 2,
    one line naming it)."""
    text = CASE.read_text(encoding="utf-8").replace("stands = 22", "stands = 1")
    for key, value in SHORT.items():
        if key != "autotune.stands":
            name = key.split(".")[1]
            lines = [ln for ln in text.splitlines() if not ln.startswith(f"{name} =")]
            text = "\n".join(lines) + f"\n{name} = {value}\n"
    case = tmp_path / "lateral.toml"
    case.write_text(text, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "DRILLSIM_PURE_PYTHON"}
    proc = subprocess.run([sys.executable, "-m", "drillsim", "run", str(case), "-o",
                           str(tmp_path / "out.csv"), "--plot", str(tmp_path / "out.png"),
                           "--quiet"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "out.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1 and rows[0]["method"] == "auto"
    assert 0.1 < float(rows[0]["mu_open"]) < 0.5
    assert float(rows[0]["sliding_time_s"]) > 100
    assert (tmp_path / "out_trace.csv").stat().st_size > 1000
    assert (tmp_path / "out.png").read_bytes()[:4] == b"\x89PNG"
    bad = subprocess.run([sys.executable, "-m", "drillsim", "run", str(case), "--end-time",
                          "10"], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "--end-time" in bad.stderr.strip().splitlines()[-1]


def test_fmu_stand_is_the_first_stand_without_rotation():
    """The FMU system's schedule (drill_lateral_autotune.ssp): the first stand's set points up
    to the slide, the top drive never commanded (the tool-face controller alone drives it
    there), the slide held ``slide_s`` after the set point, then the block stopped."""
    from drillsim.autotune.lateral import fmu_stand_schedule

    plan = LateralPlan.from_case(load_case("drill_lateral_autotune"))
    rows, times = fmu_stand_schedule(plan, 60.0, 600.0)
    full, _ = stand_schedule(plan, 60.0)
    assert [r[0] for r in rows[:-1]] == [r[0] for r in full if r[0] < times.rotate_drill_s]
    assert all(r[2] == 0.0 for r in rows)
    assert rows[-1][0] == times.setpoint_s + 600.0 and rows[-1][1] == 0.0
    assert [r[4] for r in rows if not math.isnan(r[4])] == [60.0]
