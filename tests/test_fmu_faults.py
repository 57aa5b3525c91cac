"""FMU fault tests (robustness): several instances in one process, many rollbacks, odd
communication steps, repeated instantiate/free — each in a fresh subprocess through fmpy."""

from __future__ import annotations

from pathlib import Path

import pytest
import test_fmu
from test_fmu import SMALL_CASE, run_fmu_script

# the session fixtures of test_fmu.py (the FMUs built once, DrillString extracted once)
fmu_dir = test_fmu.fmu_dir
drillstring_dir = test_fmu.drillstring_dir

OTHER_CASE = "well_lateral"


def test_two_instances_with_different_cases_are_independent(drillstring_dir: Path,
                                                           tmp_path: Path) -> None:
    res = run_fmu_script(f"""
        def drive(f, n, dtorque):
            hook = f.get("static_hook_load")
            rows = []
            for k in range(n):
                f.set("hook_load", hook); f.set("top_drive_torque", dtorque)
                f.step(0.01)
                rows.append([f.get("tool_face"), f.get("surface_torque"), f.get("bit_speed")])
            return rows
        solo = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}}, name="solo")
        alone = drive(solo, 80, 6000.0)
        a = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}}, name="a")
        b = Fmu({str(drillstring_dir)!r}, {{"case": {OTHER_CASE!r}}}, name="b")
        ra, rb = [], []
        for k in range(80):  # interleaved, one step each
            ra += drive(a, 1, 6000.0)
            rb += drive(b, 1, 6000.0)
        result({{"alone": alone, "a": ra, "b": rb,
                 "hooks": [a.get("static_hook_load"), b.get("static_hook_load")]}})
    """, cwd=tmp_path)
    assert res["a"] == res["alone"]  # bit for bit: the other instance shares nothing
    assert res["hooks"][0] != res["hooks"][1]
    assert res["b"] != res["a"]


def test_a_thousand_rollbacks_reproduce_the_same_step(drillstring_dir: Path,
                                                      tmp_path: Path) -> None:
    res = run_fmu_script(f"""
        f = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}})
        hook = f.get("static_hook_load")
        f.set("hook_load", hook); f.set("top_drive_torque", 8000.0)
        for _ in range(30):
            f.step(0.01)
        state, t0 = f.s.getFMUstate(), f.t
        seen = set()
        for _ in range(1000):
            f.s.setFMUstate(state); f.t = t0
            f.step(0.01)
            seen.add((f.get("tool_face"), f.get("surface_torque"), f.get("wob")))
        f.s.freeFMUstate(state)
        result({{"distinct": len(seen)}})
    """, cwd=tmp_path)
    assert res["distinct"] == 1


def test_zero_and_long_communication_steps(drillstring_dir: Path, tmp_path: Path) -> None:
    res = run_fmu_script(f"""
        f = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}})
        f.set("hook_load", f.get("static_hook_load")); f.set("top_drive_torque", 3000.0)
        statuses = []
        for h in (0.0, -0.01):
            try:
                f.s.doStep(f.t, h); statuses.append(0)
            except Exception as exc:  # fmpy raises on Discard/Error
                statuses.append(int(getattr(exc, "status", 99)))
        before = f.get("top_drive_angle")
        f.s.doStep(f.t, 5.0); f.t += 5.0  # 5,000 internal steps in one communication step
        after = f.get("top_drive_angle")
        result({{"statuses": statuses, "before": before, "after": after,
                 "finite": all(math.isfinite(v) for v in f.outputs().values()
                               if isinstance(v, float)), "log": LOG}})
    """, cwd=tmp_path)
    assert all(s in (0, 1, 2, 3) for s in res["statuses"])  # never fatal (4)
    assert res["after"] > res["before"] and res["finite"]


def test_repeated_instantiate_and_free_does_not_grow_memory(drillstring_dir: Path,
                                                            tmp_path: Path) -> None:
    res = run_fmu_script(f"""
        import gc
        def rss_kb():
            with open("/proc/self/statm") as fh:
                return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
        sizes = []
        for i in range(100):
            f = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}}, name=f"i{{i}}")
            f.set("hook_load", f.get("static_hook_load"))
            f.step(0.01)
            f.close()  # fmi2Terminate + fmi2FreeInstance
            INSTANCES.remove(f)  # the harness's own list must not keep it alive
            del f
            gc.collect()
            sizes.append(rss_kb())
        result({{"sizes": sizes}})
    """, cwd=tmp_path, timeout=600.0)
    sizes = res["sizes"]
    assert sizes[-1] <= 1.05 * sizes[0], (sizes[0], sizes[-1])


# --------------------------------------------------------------------------- errors (issue 7)
# Per block: parameters, the input that is made bad (None: the block has no inputs, a doStep at
# the wrong communication point is the error) and a good value for it.
BLOCKS = {
    "HoistPI": ({"kp": 1000.0, "ti": 2.0, "hook_load_bias": 5e5, "max_hook_load": 1e6},
                "block_velocity", 0.0),
    "TopDrivePI": ({"kp": 5000.0, "ti": 0.8, "torque_limit": 4e4}, "top_drive_speed", 0.0),
    "ToolFaceController": ({"dead_time": 2.0, "time_constant": 5.0, "mwd_latency": 0.0},
                           "top_drive_angle", 0.0),
    "Schedule": ({"table": "sched.csv"}, None, None),
}
BAD_PARAMETER = {"HoistPI": {"kp": -1.0}, "TopDrivePI": {"ti": 0.0},
                 "ToolFaceController": {"time_constant": -5.0}, "Schedule": {"table": "nope.csv"}}


def test_every_controller_block_fails_cleanly_again_and_again(fmu_dir: Path,
                                                              tmp_path: Path) -> None:
    """A bad input (or a doStep at the wrong time) is Discard with a logged reason, every time
    it is repeated, outputs unchanged and finite; good inputs go on. A block whose
    initialization failed refuses every doStep, with the reason, never fatal."""
    (tmp_path / "sched.csv").write_text(
        "time_s,rop_ft_per_h,top_drive_rpm,flow_gpm\n0,0,0,0\n0.5,60,30,400\n")
    res = run_fmu_script(f"""
        from fmpy.fmi1 import FMICallException
        blocks, bad_params = {BLOCKS!r}, {BAD_PARAMETER!r}
        def attempt(f, t=None):
            try:
                f.s.doStep(f.t if t is None else t, 0.01)
            except FMICallException as exc:
                return int(exc.status)
            f.t += 0.01
            return 0
        def finite(f):
            return all(math.isfinite(v) for k, v in f.outputs().items()
                       if isinstance(v, float) and k != "tool_face_setpoint")
        out = {{}}
        for name, (params, bad_input, good) in blocks.items():
            f = Fmu(str(Path({str(fmu_dir)!r}) / (name + ".fmu")), params, name=name)
            f.step(0.01)
            before = f.outputs()
            statuses = []
            for _ in range(3):
                if bad_input is None:
                    statuses.append(attempt(f, t=f.t + 1.0))  # skipped a rollback
                else:
                    f.set(bad_input, float("nan"))
                    statuses.append(attempt(f))
            same = all(v == before[k] or v != v and before[k] != before[k]  # NaN == NaN
                       for k, v in f.outputs().items())
            ok_finite = finite(f)
            if bad_input is not None:
                f.set(bad_input, good)
            recovered = attempt(f)
            g = Fmu(str(Path({str(fmu_dir)!r}) / (name + ".fmu")), bad_params[name],
                    name=name + "_bad")
            refused = [attempt(g) for _ in range(3)]
            out[name] = {{"statuses": statuses, "same": same, "finite": ok_finite,
                         "recovered": recovered, "refused": refused, "bad_finite": finite(g)}}
        result({{"blocks": out, "log": LOG}})
    """, cwd=tmp_path)
    log = res["log"]
    assert not any(m[0] == 4 for m in log)  # never fatal
    for name, r in res["blocks"].items():
        assert r["statuses"] == [2, 2, 2], name  # fmi2Discard each time
        assert r["same"] and r["finite"], name
        assert r["recovered"] == 0, name
        assert r["refused"] == [2, 2, 2], name
        assert r["bad_finite"], name
        errors = [m[2] for m in log if m[1] == name and m[0] == 3]
        assert len(errors) == 3, (name, errors)
        word = "must be finite" if BLOCKS[name][1] else "restore an earlier state"
        assert all(word in e for e in errors), errors
        refusals = [m[2] for m in log if m[1] == name + "_bad" and m[0] == 3]
        assert len(refusals) == 4  # the initialization error, then one per doStep
        assert all("refused" in m for m in refusals[1:]), refusals


@pytest.mark.parametrize("factor", [1e3, 1e9])
def test_drillstring_input_jump_is_an_error_then_refused_until_rollback(
        drillstring_dir: Path, tmp_path: Path, factor: float) -> None:
    """Hook load and top-drive torque jumping by orders of magnitude for 0.1 s: where the
    string would leave the elastic range the simulator's guard stops the step (Discard, reason
    logged: strain, time, internal step); later doSteps are refused with that reason even with
    good inputs; outputs stay the last good ones (finite, never NaN); fmi2SetFMUstate to an
    earlier state goes on. Where it stays elastic the step simply runs."""
    res = run_fmu_script(f"""
        from fmpy.fmi1 import FMICallException
        f = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}})
        hook = f.get("static_hook_load")
        f.set("hook_load", hook); f.set("top_drive_torque", 3000.0)
        f.step(0.01)
        state, t_state = f.s.getFMUstate(), f.t
        f.step(0.01)
        before = f.outputs()
        results = {{}}
        for name, value in (("hook_load", {factor!r} * hook),
                            ("top_drive_torque", {factor!r} * 3000.0)):
            f.s.setFMUstate(state); f.t = t_state
            f.step(0.01)
            f.set("hook_load", hook); f.set("top_drive_torque", 3000.0)
            f.set(name, value)
            statuses = []
            for k in range(3):
                try:
                    f.s.doStep(f.t, 0.1); statuses.append(0); f.t += 0.1
                except FMICallException as exc:
                    statuses.append(int(exc.status))
                f.set(name, hook if name == "hook_load" else 3000.0)  # good again
            out = f.outputs()
            results[name] = {{"statuses": statuses, "unchanged": out == before,
                             "finite": all(math.isfinite(v) for v in out.values()
                                           if isinstance(v, float))}}
        f.s.setFMUstate(state); f.t = t_state
        f.step(0.01)
        results["rollback"] = f.outputs() == before
        result({{"results": results, "log": LOG}})
    """, cwd=tmp_path)
    r, log = res["results"], res["log"]
    assert not any(m[0] == 4 for m in log)
    assert r["rollback"]
    errors = [m[2] for m in log if m[0] == 3]
    # 1000x the torque for 0.1 s only spins the string up (shear strain ~0.2 %): no error
    failing = {"hook_load": "axial strain"}
    if factor > 1e3:
        failing["top_drive_torque"] = "shear strain"
    for name in ("hook_load", "top_drive_torque"):
        assert r[name]["finite"], name
        if name not in failing:
            assert r[name]["statuses"] == [0, 0, 0], (name, r[name])
            continue
        assert r[name]["statuses"] == [2, 2, 2], (name, r[name])
        assert r[name]["unchanged"], name
        assert any(failing[name] in e and "elastic limit" in e and "internal step" in e
                   for e in errors), errors
    refused = [e for e in errors if "refused" in e]
    assert len(refused) == 2 * len(failing)  # two retries per failing input, with the reason
    assert all("restore an earlier state" in e for e in refused)
