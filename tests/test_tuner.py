"""The tool-face tuner (drillsim.autotune.tuner): the τ map's values at grid points exactly and
trilinear between, NaN points filled from the nearest valid one, the outside-the-grid policies,
the CSV format and its errors, the friction gate, hysteresis, background slide tests arriving
later; the tool-face controller's retune (bumpless, and equal to a fresh controller once its
memory has passed); the ToolFaceTuner and ToolFaceController FMUs through fmpy."""

from __future__ import annotations

import concurrent.futures as cf
import math
import threading
from pathlib import Path

import numpy as np
import pytest

from drillsim.analysis.tau_map import QUANTITIES, TauMap
from drillsim.autotune.tuner import (
    MIN_PLANT_GAIN,
    TauMapTable,
    ToolFaceTuner,
    TunerSettings,
    compute_map,
    read_map_csv,
    resolve_map,
    slide_test_case,
    slide_test_point,
    write_map_csv,
)
from drillsim.case import load_case
from drillsim.errors import DrillsimError

ROOT = Path(__file__).resolve().parents[1]
FT = 0.3048  # m per ft, written out
FT_PER_H = FT / 3600.0  # m/s per ft/h
MD = np.array([5000.0, 6500.0, 8000.0])
ROP = np.array([30.0, 60.0, 120.0])
MU = np.array([0.2, 0.3, 0.4])


def synthetic_map(seed: int = 1) -> TauMap:
    """Positive random values on the grid (nonlinear: interpolation is not trivially exact)."""
    rng = np.random.default_rng(seed)
    shape = (MD.size, ROP.size, MU.size)
    values = {"dead_time_s": rng.uniform(2.0, 50.0, shape),
              "time_constant_s": rng.uniform(10.0, 300.0, shape),
              "plant_gain": rng.uniform(0.2, 1.0, shape)}
    return TauMap(MD.copy(), ROP.copy(), MU.copy(), values)


def tuner_at(tuner: ToolFaceTuner, md_ft: float, rop_fph: float, mu: float, t: float = 0.0):
    return tuner.update(t, md_ft * FT, md_ft * FT, rop_fph * FT_PER_H, mu, 0.1, 0.0, 0.0)


# --------------------------------------------------------------------------- the map


def test_grid_points_exact_and_trilinear_between():
    tmap = synthetic_map()
    tuner = ToolFaceTuner(TauMapTable.from_map(tmap), TunerSettings(hysteresis=0.0))
    for i, md in enumerate(MD):
        for j, rop in enumerate(ROP):
            for k, mu in enumerate(MU):
                out = tuner_at(tuner, md, rop, mu)
                assert out.candidate == {q: tmap.values[q][i, j, k] for q in QUANTITIES}
                assert out.as_tuple() == (tmap.values["plant_gain"][i, j, k],
                                          tmap.values["dead_time_s"][i, j, k],
                                          tmap.values["time_constant_s"][i, j, k])
                assert not out.outside and out.source == "map"
    # halfway along each axis: the mean of the two neighbours; the cell centre: of all 8
    out = tuner_at(tuner, 5750.0, 30.0, 0.2)
    for q in QUANTITIES:
        v = tmap.values[q]
        assert out.candidate[q] == pytest.approx(0.5 * (v[0, 0, 0] + v[1, 0, 0]), rel=1e-13)
    out = tuner_at(tuner, 7250.0, 90.0, 0.35)
    for q in QUANTITIES:
        assert out.candidate[q] == pytest.approx(np.mean(tmap.values[q][1:, 1:, 1:]), rel=1e-13)
    # an arbitrary point: independent trilinear formula
    p = (6100.0, 47.0, 0.27)
    fr = [(p[0] - 5000.0) / 1500.0, (p[1] - 30.0) / 30.0, (p[2] - 0.2) / 0.1]
    out = tuner_at(tuner, *p)
    for q in QUANTITIES:
        v = tmap.values[q]
        expect = sum(v[a, b, c] * (fr[0] if a else 1 - fr[0]) * (fr[1] if b else 1 - fr[1])
                     * (fr[2] if c else 1 - fr[2]) for a in (0, 1) for b in (0, 1) for c in (0, 1))
        assert out.candidate[q] == pytest.approx(expect, rel=1e-12)


def test_bundled_map_reads_back_the_study_values():
    """The bundled map is the tau_map study's CSV; the tuner gives its values at its points."""
    table = read_map_csv(resolve_map("appalachia_slide"))
    study = read_map_csv(ROOT / "docs" / "validation" / "tau_map" / "tau_map.csv")
    for q in QUANTITIES:
        np.testing.assert_array_equal(table.raw.values[q], study.raw.values[q])
    tuner = ToolFaceTuner("appalachia_slide", TunerSettings(hysteresis=0.0))
    out = tuner_at(tuner, 6500.0, 60.0, 0.3)
    assert out.time_constant_s == table.raw.values["time_constant_s"][1, 1, 1]
    assert table.meta["case"].startswith("appalachia")


def test_nan_points_filled_from_the_nearest_valid_and_reported():
    tmap = synthetic_map()
    v = tmap.values
    for q in QUANTITIES:
        v[q][2, 2, 2] = math.nan  # a corner: three neighbours at one grid step, a tie
    v["time_constant_s"][1, 1, 1] = math.nan  # the centre: six neighbours at one step
    table = TauMapTable.from_map(tmap)
    for q in QUANTITIES:
        expect = np.mean([v[q][1, 2, 2], v[q][2, 1, 2], v[q][2, 2, 1]])
        assert table.tau_map.values[q][2, 2, 2] == pytest.approx(expect, rel=1e-14)
    centre = [v["time_constant_s"][i] for i in ((0, 1, 1), (2, 1, 1), (1, 0, 1), (1, 2, 1),
                                                (1, 1, 0), (1, 1, 2))]
    assert table.tau_map.values["time_constant_s"][1, 1, 1] == pytest.approx(np.mean(centre))
    assert len(table.filled) == 4
    assert any(line.startswith("8000 ft / 120 ft/h / mu 0.4: time_constant_s from")
               for line in table.filled)
    assert all(np.all(np.isfinite(table.tau_map.values[q])) for q in QUANTITIES)
    vals, _ = table.lookup(7900.0, 110.0, 0.39)  # needs the invalid point: finite
    assert all(math.isfinite(x) for x in vals.values())
    # the raw map keeps its NaN (what write_map_csv writes)
    assert math.isnan(table.raw.values["plant_gain"][2, 2, 2])
    # a nearest point that is not a tie: the single neighbour's value
    tm2 = synthetic_map(2)
    for q in QUANTITIES:
        tm2.values[q][0, 0, :] = math.nan
    t2 = TauMapTable.from_map(tm2)
    for q in QUANTITIES:
        assert t2.tau_map.values[q][0, 0, 1] == pytest.approx(np.mean(
            [tm2.values[q][1, 0, 1], tm2.values[q][0, 1, 1]]))
    tm3 = synthetic_map(3)
    tm3.values["plant_gain"][:] = math.nan
    with pytest.raises(DrillsimError, match="no valid grid point"):
        TauMapTable.from_map(tm3)


def test_outside_policies():
    tmap = synthetic_map()
    clamp = TauMapTable.from_map(tmap, policy="clamp")
    vals, outside = clamp.lookup(9000.0, 200.0, 0.1)
    assert outside
    assert vals == {q: tmap.values[q][2, 2, 0] for q in QUANTITIES}
    lin = TauMapTable.from_map(tmap, policy="linear", max_extrapolation=0.5)
    vals, outside = lin.lookup(8300.0, 60.0, 0.3)  # 300 ft beyond: 0.2 of the edge cell
    edge, inner = tmap.values["time_constant_s"][2, 1, 1], tmap.values["time_constant_s"][1, 1, 1]
    assert outside
    assert vals["time_constant_s"] == pytest.approx(max(edge + 0.2 * (edge - inner), 0.0))
    far, _ = lin.lookup(20000.0, 60.0, 0.3)  # capped at half the edge cell
    capped, _ = lin.lookup(8750.0, 60.0, 0.3)
    assert far == capped
    assert far["plant_gain"] >= MIN_PLANT_GAIN and far["dead_time_s"] >= 0.0
    with pytest.raises(DrillsimError, match="md_ft"):
        TauMapTable.from_map(tmap, policy="error").lookup(4000.0, 60.0, 0.3)
    with pytest.raises(DrillsimError, match="policy"):
        TauMapTable.from_map(tmap, policy="nearest")


def test_csv_round_trip_and_bad_files(tmp_path):
    tmap = synthetic_map()
    tmap.values["dead_time_s"][0, 1, 2] = math.nan
    path = write_map_csv(tmp_path / "m.csv", tmap, {"case": "synthetic"})
    back = read_map_csv(path)
    for q in QUANTITIES:
        np.testing.assert_array_equal(back.raw.values[q], tmap.values[q])
    assert back.meta == {"case": "synthetic"}
    lines = path.read_text().splitlines()
    header = lines.index(",".join(("md_ft", "rop_ft_per_h_set", "mu_open", *QUANTITIES)))

    def bad(text: str, match: str) -> None:
        p = tmp_path / "bad.csv"
        p.write_text(text)
        with pytest.raises(DrillsimError, match=match) as err:
            read_map_csv(p)
        assert str(p) in str(err.value)

    body = lines[header:]
    bad("\n".join([body[0].replace("plant_gain", "k")] + body[1:]), "missing column.*plant_gain")
    bad("\n".join(body[:3] + ["x" + body[3]] + body[4:]), "row 4.*not a number")
    bad("\n".join(body[:-1]), "not a full grid")
    bad("\n".join(body + [body[1]]), "appears twice")
    bad("\n".join(body[:2]), "axis needs >= 2")
    with pytest.raises(DrillsimError, match="no such tau map.*appalachia_slide"):
        resolve_map("no_such_map")


# --------------------------------------------------------------------------- the tuner


def test_hysteresis_publishes_only_real_changes():
    tmap = synthetic_map()
    tmap.values["time_constant_s"][:] = np.linspace(100.0, 200.0, 3)[:, None, None]  # τ(MD)
    tmap.values["dead_time_s"][:] = 10.0
    tmap.values["plant_gain"][:] = 0.8
    tuner = ToolFaceTuner(TauMapTable.from_map(tmap), TunerSettings(hysteresis=0.10))
    published, retunes = [], []
    for n, md in enumerate(np.arange(5000.0, 8000.1, 10.0)):  # τ grows 1/3 s per 10 ft
        out = tuner_at(tuner, md, 60.0, 0.3, t=float(n))
        published.append(out.time_constant_s)
        retunes.append(out.retunes)
        # the published value is never more than 10 % off the candidate
        assert abs(out.candidate["time_constant_s"] - out.time_constant_s) <= (
            0.10 * out.time_constant_s + 1e-9)
        assert out.published == (n == 0 or retunes[-1] != retunes[-2])
    steps = np.unique(published)
    assert retunes[0] == 1 and retunes[-1] == len(steps)
    assert 6 <= len(steps) <= 8  # 100 → 200 s in > 10 % steps: 1.1^7 ≈ 1.95
    assert np.all(np.diff(steps) / steps[:-1] > 0.10)
    # back and forth across a threshold by less than 10 %: no new publication
    before = tuner_at(tuner, 8000.0, 60.0, 0.3).retunes
    for md in (7900.0, 8000.0, 7950.0, 7880.0):
        assert tuner_at(tuner, md, 60.0, 0.3).retunes == before


def test_friction_gate_rop_hold_and_hole_depth():
    tmap = synthetic_map()
    tuner = ToolFaceTuner(TauMapTable.from_map(tmap),
                          TunerSettings(hysteresis=0.0, prior_mu_open=0.3, max_mu_sd=0.05))
    out = tuner.update(0.0, 6000 * FT, 6500 * FT, 60 * FT_PER_H, 0.4, 0.1, 0.2, 0.01)
    assert out.mu_open == 0.3 and "not used" in out.message  # σ too large: the prior
    assert out.md_ft == pytest.approx(6500.0)  # the hole depth, not the bit depth
    out = tuner.update(1.0, 6000 * FT, 6500 * FT, 0.0, 0.4, 0.1, 0.02, 0.01)
    assert out.mu_open == 0.4 and out.rop_ft_per_h == pytest.approx(60.0)  # ROP 0: held
    out = tuner.update(2.0, 6000 * FT, 6500 * FT, 30 * FT_PER_H, math.nan, 0.1, 0.02, 0.01)
    assert out.mu_open == 0.4 and out.rop_ft_per_h == pytest.approx(30.0)
    assert out.candidate == {q: tmap.values[q][1, 0, 2] for q in QUANTITIES}
    out = tuner.update(3.0, 6000 * FT, 0.0, 30 * FT_PER_H, 0.4)  # no hole depth: bit depth
    assert out.md_ft == pytest.approx(6000.0)
    with pytest.raises(DrillsimError, match="hole_depth_m"):
        tuner.update(4.0, 6000 * FT, math.nan, 30 * FT_PER_H, 0.4)
    state = tuner.get_state()
    a = tuner.update(5.0, 7000 * FT, 7000 * FT, 90 * FT_PER_H, 0.35)
    tuner.set_state(state)
    assert tuner.update(5.0, 7000 * FT, 7000 * FT, 90 * FT_PER_H, 0.35) == a


def test_background_tests_arrive_later_and_correct_the_map_by_ratio():
    """A stand deeper (or a friction change) starts a test; until it is done the map alone is
    used; then the map scaled by test / map at the test's point."""
    tmap = synthetic_map()
    table = TauMapTable.from_map(tmap)
    gate = threading.Event()
    calls = []

    def fake_test(case, md_ft, rop, mu_open, mu_cased, dt_s, observe_s):
        calls.append((md_ft, rop, mu_open, mu_cased))
        gate.wait(10.0)
        at, _ = table.lookup(md_ft, rop, mu_open)
        return {"md_ft": md_ft, "rop_ft_per_h_set": rop, "mu_open": mu_open, "valid": True,
                "dead_time_s": 2.0 * at["dead_time_s"], "time_constant_s": 1.5 * at[
                    "time_constant_s"], "plant_gain": at["plant_gain"]}

    with cf.ThreadPoolExecutor(max_workers=1) as ex:
        tuner = ToolFaceTuner(table, TunerSettings(hysteresis=0.0, background="thread"),
                              case="appalachia", executor=ex, test_function=fake_test)
        out = tuner_at(tuner, 6000.0, 60.0, 0.3)
        assert out.test_running and out.tests_started == 1 and out.source == "map"
        assert calls and calls[0][0] == pytest.approx(6000.0) and calls[0][3] == 0.1
        out = tuner_at(tuner, 6050.0, 60.0, 0.3, t=1.0)  # still running: the map
        assert out.source == "map" and out.tests_done == 0
        gate.set()
        while tuner._future is not None and not tuner._future.done():
            threading.Event().wait(0.01)
        out = tuner_at(tuner, 6050.0, 60.0, 0.3, t=2.0)
        assert out.tests_done == 1 and out.source == "map+test" and not out.test_running
        at, _ = table.lookup(6050.0, 60.0, 0.3)
        assert out.candidate["dead_time_s"] == pytest.approx(2.0 * at["dead_time_s"])
        assert out.candidate["time_constant_s"] == pytest.approx(1.5 * at["time_constant_s"])
        assert out.candidate["plant_gain"] == pytest.approx(at["plant_gain"])
        assert tuner_at(tuner, 6080.0, 60.0, 0.3, t=3.0).tests_started == 1  # < a stand
        assert tuner_at(tuner, 6100.0, 60.0, 0.3, t=4.0).tests_started == 2  # > 90 ft
        tuner.close()
        out = tuner_at(tuner, 6100.0, 60.0, 0.36, t=5.0)  # μ moved by 0.06 > 0.03
        assert out.tests_started == 3
        tuner.close()


def test_failed_background_test_is_counted_not_used():
    def broken(case, md_ft, rop, mu_open, mu_cased, dt_s, observe_s):
        return {"md_ft": md_ft, "valid": False, "invalid_reason": "not settled"}

    class Now(cf.Executor):  # runs at submit: the result is there at the next update
        def submit(self, fn, /, *args, **kwargs):
            f: cf.Future = cf.Future()
            f.set_result(fn(*args, **kwargs))
            return f

    tuner = ToolFaceTuner(TauMapTable.from_map(synthetic_map()),
                          TunerSettings(background="process"), case="appalachia",
                          executor=Now(), test_function=broken)
    tuner_at(tuner, 6000.0, 60.0, 0.3)
    out = tuner_at(tuner, 6000.0, 60.0, 0.3, t=1.0)
    assert out.tests_failed == 1 and out.source == "map" and "not settled" in out.message
    # no map, tests only: nothing to publish until a valid test arrives
    with pytest.raises(DrillsimError, match="needs a tau map"):
        ToolFaceTuner(None)
    only = ToolFaceTuner(None, TunerSettings(background="thread"), case="appalachia",
                         executor=Now(), test_function=broken)
    out = tuner_at(only, 6000.0, 60.0, 0.3)
    assert out.source == "none" and math.isnan(out.time_constant_s) and out.retunes == 0


def test_inline_test_is_used_in_the_update_that_starts_it_with_the_profile_in_ft():
    """background = inline: the test runs inside the update and its result is the candidate
    at once (deterministic); the estimated zones reach the test in ft, the last zone's open
    bottom as 1e6 ft; without zones the test is called with the 7 plain arguments."""
    table = TauMapTable.from_map(synthetic_map())
    seen = []

    def test(case, md_ft, rop, mu_open, mu_cased, dt_s, observe_s, **kw):
        seen.append(kw)
        at, _ = table.lookup(md_ft, rop, mu_open)
        return {"md_ft": md_ft, "rop_ft_per_h_set": rop, "mu_open": mu_open, "valid": True,
                "dead_time_s": 3.0 * at["dead_time_s"], "time_constant_s": 2.0
                * at["time_constant_s"], "plant_gain": 0.5 * at["plant_gain"]}

    tuner = ToolFaceTuner(table, TunerSettings(hysteresis=0.0, background="inline"),
                          case="appalachia", test_function=test)
    zones = [(5000 * FT, 6000 * FT, 0.25), (6000 * FT, math.inf, 0.4)]
    out = tuner.update(0.0, 6000 * FT, 6000 * FT, 60 * FT_PER_H, 0.3, 0.1, 0.0, 0.0,
                       open_hole_zones=zones)
    at, _ = table.lookup(6000.0, 60.0, 0.3)
    assert out.tests_done == 1 and out.source == "map+test" and out.published
    assert out.time_constant_s == pytest.approx(2.0 * at["time_constant_s"])
    assert out.dead_time_s == pytest.approx(3.0 * at["dead_time_s"])
    assert out.plant_gain == pytest.approx(0.5 * at["plant_gain"])
    assert seen[0]["open_hole_intervals"] == [[pytest.approx(5000.0), pytest.approx(6000.0),
                                                0.25], [pytest.approx(6000.0), 1e6, 0.4]]
    plain = ToolFaceTuner(table, TunerSettings(background="inline"), case="appalachia",
                          test_function=test)
    tuner_at(plain, 6000.0, 60.0, 0.3)
    assert seen[-1] == {}
    with pytest.raises(DrillsimError, match="open_hole_zones"):
        tuner.update(1.0, 6000 * FT, 6000 * FT, 60 * FT_PER_H, 0.3,
                     open_hole_zones=[(6000 * FT, 5000 * FT, 0.3)])


def test_slide_test_case_replaces_the_cases_friction_profile():
    """A case's own friction intervals (a plant's truth) never reach a slide test: replaced by
    the given profile, or emptied."""
    truth = load_case("drill_lateral_autotune")
    assert truth.value("friction", "intervals")  # the plant's truth is a profile
    bare = slide_test_case(truth, 7000.0, 0.3, 0.12)
    assert bare.value("friction", "intervals") == []
    assert bare.value("friction", "open_hole") == 0.3
    assert bare.value("friction", "cased") == 0.12
    assert bare.value("well", "hole_depth_ft") == bare.value("string", "bit_depth_ft") == 7000
    est = slide_test_case(truth, 7000.0, 0.3, None, [[5000.0, 6500.0, 0.26]])
    assert est.value("friction", "intervals") == [[5000.0, 6500.0, 0.26]]
    assert est.value("friction", "cased") == truth.value("friction", "cased")


def test_real_background_slide_test_agrees_with_the_map_at_its_grid_point():
    """The simulator's own slide test in a worker process (5,000 ft, 60 ft/h, μ 0.3, observed
    200 s: ~8 s of one core) arrives later and reproduces the bundled map's point within 2 %
    (the map observed 900 s): the ratio correction then barely moves the map."""
    import time

    tuner = ToolFaceTuner("appalachia_slide",
                          TunerSettings(background="process", test_observe_s=200.0),
                          case="appalachia")
    try:
        first = tuner_at(tuner, 5000.0, 60.0, 0.3)
        assert first.test_running and first.source == "map"
        began = time.perf_counter()
        out = first
        while out.tests_done == 0 and time.perf_counter() - began < 120.0:
            time.sleep(0.2)
            out = tuner_at(tuner, 5000.0, 60.0, 0.3, t=1.0)
    finally:
        tuner.close()
    assert out.tests_done == 1 and out.tests_failed == 0 and out.source == "map+test"
    for q in QUANTITIES:
        assert out.candidate[q] == pytest.approx(first.candidate[q], rel=0.02), q
    assert out.retunes == 1  # within the hysteresis: nothing new published


def _plane_test(case, md_ft, rop, mu_open, mu_cased, dt_s, observe_s):
    """A stand-in slide test: a known plane in (MD, ROP, μ); invalid at one point."""
    valid = not (md_ft == 8000.0 and rop == 120.0 and mu_open == 0.4)
    return {"md_ft": md_ft, "rop_ft_per_h_set": rop, "mu_open": mu_open, "valid": valid,
            "dead_time_s": md_ft / 1000.0, "time_constant_s": md_ft / 100.0 - rop / 10.0
            + 100.0 * mu_open, "plant_gain": 1.0 - mu_open, "mu_cased": mu_cased}


def test_compute_map_assembles_the_grid_and_round_trips(tmp_path):
    tmap, rows = compute_map("appalachia", MD, ROP, MU, mu_cased=0.15,
                             test_function=_plane_test)
    assert len(rows) == 27 and all(r["mu_cased"] == 0.15 for r in rows)
    i, j, k = 1, 2, 0
    assert tmap.values["time_constant_s"][i, j, k] == 65.0 - 12.0 + 20.0
    assert math.isnan(tmap.values["plant_gain"][2, 2, 2])  # the invalid point
    back = read_map_csv(write_map_csv(tmp_path / "m.csv", tmap))
    assert back.lookup(6500.0, 120.0, 0.2)[0]["time_constant_s"] == 73.0
    assert len(back.filled) == 3


def test_from_design_hand_gain_survives_a_retune():
    from drillsim.control.blocks import ToolFaceController
    from drillsim.control.toolface_design import FopdtPlant, design_tool_face

    d = design_tool_face(FopdtPlant(4.0, 20.0, 1.0), mwd_period_s=20.0, mwd_latency_s=5.0,
                         law="wait")
    ctl = ToolFaceController.from_design(d, gain=1.2)
    assert ctl.gain == 1.2 and ctl.settle_factor == d.settle_factor
    ctl.retune(0.6, 12.0, 60.0)
    fresh = design_tool_face(FopdtPlant(12.0, 60.0, 0.6), mwd_period_s=20.0,
                             mwd_latency_s=5.0, law="wait")
    assert ctl.gain == 1.2 and ctl.settle_factor == fresh.settle_factor
    assert ctl.wait_s == pytest.approx(12.0 + fresh.settle_factor * 60.0)


def test_slide_test_point_reports_a_bad_case_as_a_row():
    row = slide_test_point("appalachia", -10.0, 60.0, 0.3)
    assert row["valid"] is False and "error" in row and row["md_ft"] == -10.0


# --------------------------------------------------------------------------- controller retune


def fopdt_loop(ctl, plant, setpoint, end_s, dt=0.1, period_s=20.0, latency_s=5.0,
               hook=None, start_deg=0.0):
    """The law against an exact FOPDT plant (K, T_d, τ; ideal top drive), MWD sampled and
    late. ``hook(k, t, ctl)`` runs before each step. Returns commands, angles [rad], tool
    faces [deg] per step."""
    from drillsim.physics.telemetry import MwdTelemetry

    k_gain, td, tau = plant
    mwd = MwdTelemetry(period_s, latency_s, initial_deg=start_deg)
    history = [0.0] * (round(td / dt) + 1)
    theta, y = 0.0, 0.0
    lag = 1.0 - math.exp(-dt / tau)
    reported = mwd.step(0.0, start_deg)
    cmds, thetas, ys = [], [], []
    for k in range(round(end_s / dt)):
        t = k * dt
        if hook is not None:
            hook(k, t, ctl)
        sp = setpoint(t) if callable(setpoint) else setpoint
        cmd = ctl.step(sp, reported, theta, dt, new_sample=mwd.new_sample)
        cmds.append(cmd)
        thetas.append(theta)
        theta += cmd * dt
        history.append(math.degrees(theta))
        y += lag * (k_gain * history.pop(0) - y)
        ys.append(start_deg + y)
        reported = mwd.step(t + dt, (start_deg + y) % 360.0)
    return np.array(cmds), np.array(thetas), np.array(ys)


def designed(k, td, tau, law="predictor"):
    from drillsim.control.blocks import ToolFaceController
    from drillsim.control.toolface_design import FopdtPlant, design_tool_face

    d = design_tool_face(FopdtPlant(td, tau, k), mwd_period_s=20.0, mwd_latency_s=5.0, law=law)
    return ToolFaceController.from_design(d, deadband_deg=2.0), d


@pytest.mark.parametrize("law", ["predictor", "wait"])
def test_retune_mid_move_is_bumpless(law):
    """Retuned in the middle of a move: the command goes on exactly as without the retune
    until the move has landed on its target (no jump at the retune instant), the next move
    uses the new design."""
    old, new = (1.0, 4.0, 20.0), (0.6, 12.0, 60.0)
    ref, _ = designed(*old, law=law)
    cmds_ref, _, _ = fopdt_loop(ref, (0.7, 8.0, 40.0), 90.0, 600.0)
    moving = np.nonzero(np.abs(cmds_ref) > 0)[0]
    k_r = int(moving[0] + 5)  # 0.5 s into the first move (accelerating)
    assert abs(cmds_ref[k_r]) > 0

    def hook(k, t, ctl):
        if k == k_r:
            ctl.retune(*new)

    ctl, _ = designed(*old, law=law)
    cmds, thetas, _ = fopdt_loop(ctl, (0.7, 8.0, 40.0), 90.0, 600.0, hook=hook)
    end = k_r + int(np.nonzero(cmds_ref[k_r:] == 0.0)[0][0])  # the first move has ended
    np.testing.assert_array_equal(cmds[:end + 1], cmds_ref[:end + 1])
    jump = abs(cmds[k_r] - cmds[k_r - 1])
    assert jump <= 10.0 * 2 * math.pi / 60 * 0.1 + 1e-12  # the profile's ramp, 10 rpm/s
    fresh, d_new = designed(*new, law=law)
    assert (ctl.gain, ctl.settle_factor, ctl.plant_gain, ctl.dead_time_s,
            ctl.time_constant_s) == (fresh.gain, fresh.settle_factor, 0.6, 12.0, 60.0)
    assert ctl.retunes == 1 and ctl.design == d_new
    assert not np.array_equal(cmds, cmds_ref)  # later moves follow the new design


@pytest.mark.parametrize("law", ["predictor", "wait"])
def test_retuned_equals_a_fresh_controller_after_its_memory(law):
    """A controller retuned at t_r and one designed fresh for the new model (both fed the same
    measurements, the plant driven by the first) give the same commands, bit for bit, once
    the memory of the moves made before the retune has passed; without the retune they
    do not."""
    old, new = (1.0, 4.0, 20.0), (0.7, 8.0, 40.0)
    t_r = 200.0
    a, _ = designed(*old, law=law)
    memory = designed(*new, law=law)[0].memory_s
    t_on = t_r + 60.0 + memory + 30.0  # the last old move ends by t_r + move timeout

    def setpoint(t):
        if t < t_r:
            return 90.0
        return math.nan if t < t_on else 200.0

    shadows = {"fresh": designed(*new, law=law)[0], "not retuned": designed(*old, law=law)[0]}
    out: dict[str, list[float]] = {n: [] for n in shadows}

    class Tee:  # drive the plant with `a`, feed every controller the same measurements
        def __init__(self, main):
            self.main = main

        def step(self, sp, mwd, theta, dt, new_sample=None):
            for n, c in shadows.items():
                out[n].append(c.step(sp, mwd, theta, dt, new_sample=new_sample))
            return self.main.step(sp, mwd, theta, dt, new_sample=new_sample)

    def hook(k, t, ctl):
        if abs(t - t_r) < 1e-9:
            a.retune(*new)

    dt = 0.1
    cmds, _, ys = fopdt_loop(Tee(a), (0.7, 8.0, 40.0), setpoint, t_on + 800.0, dt=dt, hook=hook)
    k_on = round(t_on / dt)
    assert np.count_nonzero(cmds[k_on:]) > 10  # it moved after t_on
    np.testing.assert_array_equal(cmds[k_on:], np.array(out["fresh"][k_on:]))
    assert not np.array_equal(cmds[:k_on], np.array(out["fresh"][:k_on]))
    assert not np.array_equal(cmds[k_on:], np.array(out["not retuned"][k_on:]))
    assert abs(ys[-1] - 200.0) < 5.0


def test_retune_without_a_design_keeps_the_loop_gain_and_restores_with_state():
    from drillsim.control.blocks import ToolFaceController

    ctl = ToolFaceController(4.0, 20.0, gain=0.8, plant_gain=1.0, predictor=True,
                             settle_factor=2.0)
    ctl.step(90.0, 0.0, 0.0, 0.1)
    state = ctl.get_state()
    ctl.retune(0.5, 10.0, 50.0)
    assert ctl.gain == pytest.approx(1.6) and ctl.settle_factor == 2.0
    assert ctl.get_state()["design"]["time_constant_s"] == 50.0
    ctl.set_state(state)
    assert (ctl.gain, ctl.plant_gain, ctl.time_constant_s, ctl.retunes) == (0.8, 1.0, 20.0, 0)
    with pytest.raises(DrillsimError):
        ctl.retune(0.0, 1.0, 1.0)
    with pytest.raises(DrillsimError):
        ctl.retune(1.0, -1.0, 1.0)
    assert ctl.gain == 0.8  # a refused retune changes nothing


# --------------------------------------------------------------------------- the FMUs


@pytest.fixture(scope="module")
def block_fmus(tmp_path_factory) -> dict[str, Path]:
    """ToolFaceController.fmu and ToolFaceTuner.fmu built as build_fmu.py builds every
    pythonfmu block (one staged drillsim, common helper, defaults; fmpy validates them)."""
    import sys
    import tempfile

    from fmpy.validation import validate_fmu
    from pythonfmu.builder import FmuBuilder

    sys.path.insert(0, str(ROOT))
    try:
        import build_fmu as bf
    finally:
        sys.path.remove(str(ROOT))
    out = tmp_path_factory.mktemp("tuner_fmus")
    built = {}
    with tempfile.TemporaryDirectory() as tmp:
        files = bf._stage(Path(tmp), {"ToolFaceTuner": {}, "ToolFaceController": {}})
        for name in ("ToolFaceController", "ToolFaceTuner"):
            path = Path(FmuBuilder.build_FMU(bf.SLAVES[name], dest=out, project_files=files,
                                             **bf.FMI_OPTIONS))
            bf._rewrite_model_description(name, path)
            assert validate_fmu(str(path)) == []
            built[name] = path
    return built


def _tool_face_fmu_module():
    import importlib.util
    import sys

    sys.path.insert(0, str(ROOT / "fmu_src"))
    try:
        spec = importlib.util.spec_from_file_location(
            "drillsim_tool_face_fmu_for_test", ROOT / "controllers" / "drillsim_tool_face_fmu.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(ROOT / "fmu_src"))
    return mod


def _reference_law(params, redesign=False):
    """The law exactly as ToolFaceController.fmu has always built it from its parameters
    (``redesign``: the same law from ``from_design``, which retune redesigns)."""
    from drillsim.control.blocks import ToolFaceController
    from drillsim.control.toolface_design import FopdtPlant, design_tool_face

    mod = _tool_face_fmu_module()
    kwargs = {key: float(params.get(name, default)) / factor
              for name, _, default, key, factor, _ in mod.PARAMETERS}
    plant = FopdtPlant(kwargs.pop("dead_time_s"), kwargs.pop("time_constant_s"),
                       kwargs.pop("plant_gain"))
    design = design_tool_face(plant, mwd_period_s=kwargs.pop("mwd_period_s"),
                              mwd_latency_s=kwargs["mwd_latency_s"],
                              phase_margin_deg=kwargs.pop("phase_margin_deg"), law="predictor")
    kwargs.pop("gain"), kwargs.pop("settle_factor")
    if redesign:
        return ToolFaceController.from_design(design, max_corrections=2, **kwargs)
    return ToolFaceController(max_corrections=2, **{**design.controller_kwargs(), **kwargs})


def _mwd_sequence(n: int) -> list[float]:
    """A synthetic MWD trace: a new value every 40 steps creeping towards the set point."""
    return [10.0 + 15.0 * (k // 40) + 0.25 * (k // 40) ** 2 for k in range(n)]


def test_tool_face_fmu_retune_inputs_at_0_change_nothing(block_fmus, tmp_path):
    """ToolFaceController.fmu through fmpy: with the retune inputs at 0, and with one within
    the tolerance, the outputs are the law's of the parameters bit for bit; a connected model
    redesigns at that step exactly as ToolFaceController.retune; a negative input is a
    warning, not an error."""
    import json

    from test_fmu import run_fmu_script

    params = {"dead_time": 4.0, "time_constant": 20.0, "plant_gain": 1.0}
    n, k_r, dt = 400, 130, 0.5
    mwd = _mwd_sequence(n)
    code = f"""
        params, mwd, n, k_r, dt = {json.dumps(params)}, {mwd!r}, {n}, {k_r}, {dt}

        def run(retune=None, name="tf"):
            f = Fmu({str(block_fmus["ToolFaceController"])!r}, params, name=name)
            theta, out, statuses = 0.0, [], []
            for k in range(n):
                if retune is not None and k == k_r:
                    for key, v in retune.items():
                        f.set(key, v)
                f.set("tool_face_setpoint", 100.0)
                f.set("tool_face_mwd", mwd[k])
                f.set("top_drive_angle", theta)
                f.s.doStep(f.t, dt)
                f.t += dt
                u = f.get("top_drive_speed_setpoint")
                out.append(u)
                theta += u * dt
            return out, f.get("retunes")

        plain, r0 = run()
        within, r1 = run({{"time_constant_in": 20.1}}, "within")
        retuned, r2 = run({{"plant_gain_in": 0.6, "dead_time_in": 12.0,
                           "time_constant_in": 60.0}}, "retuned")
        negative, r3 = run({{"dead_time_in": -1.0}}, "negative")
        result({{"plain": plain, "within": within, "retuned": retuned, "negative": negative,
                 "retunes": [r0, r1, r2, r3], "log": LOG}})
    """
    res = run_fmu_script(code, tmp_path)

    def reference(retune_at=None):
        law = _reference_law(params, redesign=retune_at is not None)
        theta, out = 0.0, []
        for k in range(n):
            if retune_at is not None and k == retune_at:
                law.retune(0.6, 12.0, 60.0)
            u = law.step(100.0, mwd[k], theta, dt)
            out.append(u)
            theta += u * dt
        return out

    ref = reference()
    assert np.count_nonzero(ref) > 10  # it moved
    assert res["plain"] == ref  # bit for bit
    assert res["within"] == ref and res["negative"] == ref
    assert res["retuned"] == reference(k_r) and res["retuned"] != ref
    assert res["retunes"] == [0, 0, 1, 0]
    warnings = [m for s, i, m in res["log"] if s == 1 and i == "negative"]
    assert any("dead_time_in = -1.0 ignored" in m for m in warnings), res["log"]


def test_tuner_fmu_runs_and_feeds_the_controller(block_fmus, tmp_path):
    """ToolFaceTuner.fmu through fmpy: a map file's values at a grid point, the filled
    invalid point (the bundled map with one point made invalid), clamped outside; the outputs
    wired into ToolFaceController.fmu's retune inputs redesign it; a missing map is an error
    at initialization, never a crash."""
    import json

    from test_fmu import run_fmu_script

    bundled = read_map_csv(resolve_map("appalachia_slide"))
    holed = bundled.raw
    for q in QUANTITIES:
        holed.values[q][2, 2, 2] = math.nan  # 8,000 ft / 120 ft/h / μ 0.4: an invalid test
    map_path = write_map_csv(tmp_path / "holed_map.csv", holed, bundled.meta)

    points = [(6500.0, 60.0, 0.3, 0.01), (6500.0, 60.0, 0.3, 0.01), (8000.0, 120.0, 0.4, 0.01),
              (9000.0, 120.0, 0.4, 0.01), (9000.0, 120.0, 0.25, 0.5)]
    code = f"""
        from fmpy.fmi1 import FMICallException
        points, FT, FPH = {json.dumps(points)}, {FT!r}, {FT_PER_H!r}
        tu = Fmu({str(block_fmus["ToolFaceTuner"])!r}, {{"tau_map": {str(map_path)!r}}},
                 name="tuner")
        tf = Fmu({str(block_fmus["ToolFaceController"])!r}, {{}}, name="tf")
        before = [tu.get(n) for n in ("plant_gain", "dead_time", "time_constant")]
        out = []

        def feed(md, rop, mu, sd):
            for name, v in (("bit_depth", md * FT), ("hole_depth", md * FT),
                            ("rop_setpoint", rop * FPH), ("mu_open", mu), ("mu_cased", 0.1),
                            ("mu_open_sd", sd), ("mu_cased_sd", 0.01)):
                tu.set(name, v)

        for i, (md, rop, mu, sd) in enumerate(points):
            if i == 2:
                saved, t_saved = tu.s.getFMUstate(), tu.t
            feed(md, rop, mu, sd)
            tu.step(1.0)
            row = [tu.get(n) for n in ("plant_gain", "dead_time", "time_constant", "retunes",
                                       "outside_map")]
            tf.set("plant_gain_in", row[0])
            tf.set("dead_time_in", row[1])
            tf.set("time_constant_in", row[2])
            tf.set("tool_face_setpoint", 0.0)
            tf.set("tool_face_mwd", 0.0)
            tf.set("top_drive_angle", 0.0)
            tf.step(1.0)
            out.append(row + [tf.get("retunes")])
        tu.s.setFMUstate(saved)
        tu.t = t_saved
        feed(*points[2])
        tu.step(1.0)
        again = [tu.get(n) for n in ("plant_gain", "dead_time", "time_constant", "retunes",
                                     "outside_map")]
        bad = Fmu({str(block_fmus["ToolFaceTuner"])!r}, {{"tau_map": "no_such_map"}},
                  name="bad")
        try:
            bad.s.doStep(0.0, 1.0)
            refused = None
        except FMICallException as exc:
            refused = exc.status
        result({{"before": before, "out": out, "again": again, "refused": refused,
                 "log": LOG}})
    """
    res = run_fmu_script(code, tmp_path)
    table = read_map_csv(map_path)
    tuner = ToolFaceTuner(table)
    expect = []
    for md, rop, mu, sd in points:
        o = tuner.update(0.0, md * FT, md * FT, rop * FT_PER_H, mu, 0.1, sd, 0.01)
        expect.append([o.plant_gain, o.dead_time_s, o.time_constant_s, o.retunes, o.outside])
    assert res["before"] == [0.0, 0.0, 0.0]
    got = res["out"]
    assert [r[:5] for r in got] == expect
    v = table.raw.values
    assert got[0][:3] == [v["plant_gain"][1, 1, 1], v["dead_time_s"][1, 1, 1],
                          v["time_constant_s"][1, 1, 1]]
    assert got[2][3] == 2 and all(math.isfinite(x) for x in got[2][:3])  # the filled point
    assert got[3][4] is True and got[3][:3] == got[2][:3]  # clamped: the 8,000 ft values
    assert got[4][:3] == got[3][:3]  # σ 0.5: the estimate is not used
    assert [r[5] for r in got] == [1, 1, 2, 2, 2]  # the controller redesigned per publication
    assert res["again"] == got[2][:5]  # rolled back by FMU state, the same step again
    errors = [m for s, i, m in res["log"] if s == 3 and i == "bad"]
    assert any("no_such_map" in m for m in errors), res["log"]
    assert res["refused"] == 2
    filled = [m for s, i, m in res["log"] if s == 1 and i == "tuner"]
    assert any("8000 ft / 120 ft/h / mu 0.4: time_constant_s from" in m for m in filled)


def test_tuner_fmu_background_process_test_arrives_and_leaves_nothing_behind(block_fmus,
                                                                            tmp_path):
    """background = process inside an fmpy master: the slide test's result arrives during the
    run; terminating the FMU kills the worker, so the master's process ends (a worker left
    behind would hold the subprocess's pipes open: this test would time out)."""
    from test_fmu import run_fmu_script

    code = f"""
        tu = Fmu({str(block_fmus["ToolFaceTuner"])!r},
                 {{"background": "process", "test_observe": 200.0}}, name="tuner")
        for name, v in (("bit_depth", 5000 * {FT!r}), ("hole_depth", 5000 * {FT!r}),
                        ("rop_setpoint", 60 * {FT_PER_H!r}), ("mu_open", 0.3),
                        ("mu_cased", 0.1), ("mu_open_sd", 0.01), ("mu_cased_sd", 0.01)):
            tu.set(name, v)
        began = time.perf_counter()
        while tu.get("tests_done") == 0 and time.perf_counter() - began < 90.0:
            tu.step(1.0)
            time.sleep(0.2)
        result({{"done": tu.get("tests_done"), "failed": tu.get("tests_failed"),
                 "tau": tu.get("time_constant"), "wall": time.perf_counter() - began}})
    """
    res = run_fmu_script(code, tmp_path, timeout=150.0)
    assert res["done"] == 1 and res["failed"] == 0
    assert res["tau"] == pytest.approx(21.53, rel=0.02)  # the map's 5,000 ft point
