"""FMU fault tests (robustness): several instances in one process, many rollbacks, odd
communication steps, repeated instantiate/free — each in a fresh subprocess through fmpy."""

from __future__ import annotations

from pathlib import Path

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
