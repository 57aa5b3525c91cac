"""The pythonfmu FMUs (build_fmu.py --python-plants: the plants as pythonfmu FMUs, and the
controller blocks): model descriptions, loading from elsewhere, a closed loop, error paths and
FMU state. The native plants are tested in test_native_fmu.py.

The FMUs are built once per session in a subprocess. Every FMU is loaded in a fresh
subprocess (pythonfmu keeps a loaded module for the life of the process, so in-process
loading would test stale code) with the project's ``fmu_src`` removed from ``sys.path``: the
bundled ``drillsim`` must be the one that runs.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
FMU_SRC = ROOT / "fmu_src"
FMUS = ("DrillString", "HoistPI", "TopDrivePI", "ToolFaceController", "Schedule")
SMALL_CASE = "string1_step"  # bundled: string #1 in the vertical well, off bottom

# Conversion factors written out independently of drillsim.units.
LBF = 4.4482216152605  # N per lbf
FT = 0.3048  # m per ft
RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
PSI = 6894.757293168  # Pa per psi
GPM = 3.785411784e-3 / 60.0  # m³/s per gal/min

# Loaded first in every subprocess: drop the project's fmu_src from sys.path, a logger that
# keeps every message, and a small FMU wrapper around fmpy's FMU2Slave.
PRELUDE = r'''
import json, math, os, sys, time
from pathlib import Path
_src = Path(os.environ["DRILLSIM_TEST_FMU_SRC"]).resolve()
sys.path[:] = [p for p in sys.path if not p or Path(p).resolve() != _src]
assert "drillsim" not in sys.modules
# As a master should (see drillsim_fmu_common.preload_native_libraries): scipy's native
# libraries loaded before the first pythonfmu FMU, or the process may abort at exit.
import scipy.linalg
import ctypes
import fmpy.fmi2 as f2
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.logging import addLoggerProxy

LOG = []

def _log(env, instance, status, category, message):
    LOG.append([int(status), instance.decode(), message.decode("utf-8", "replace")])

CALLBACKS = f2.fmi2CallbackFunctions()
CALLBACKS.logger = f2.fmi2CallbackLoggerTYPE(_log)
CALLBACKS.allocateMemory = f2.fmi2CallbackAllocateMemoryTYPE(f2.calloc)
CALLBACKS.freeMemory = f2.fmi2CallbackFreeMemoryTYPE(f2.free)
addLoggerProxy(ctypes.byref(CALLBACKS))  # formats the printf-style message, as fmpy does
INSTANCES = []


class Fmu:
    def __init__(self, path, params=None, name=None, start=0.0):
        t0 = time.perf_counter()
        self.dir = str(path if os.path.isdir(path) else extract(path))
        self.md = read_model_description(self.dir)
        self.var = {v.name: v for v in self.md.modelVariables}
        ident = self.md.coSimulation.modelIdentifier
        self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=ident,
                           instanceName=name or ident)
        self.s.instantiate(callbacks=CALLBACKS, loggingOn=True)
        t1 = time.perf_counter()
        self.s.setupExperiment(startTime=start)
        self.s.enterInitializationMode()
        for key, value in (params or {}).items():
            self.set(key, value)
        self.s.exitInitializationMode()
        self.t = start
        self.instantiate_s, self.init_s = t1 - t0, time.perf_counter() - t1
        self.open = True
        INSTANCES.append(self)

    def close(self):
        if self.open:
            self.open = False
            self.s.terminate()
            self.s.freeInstance()

    def set(self, name, value):
        v = self.var[name]
        setter = {"Real": self.s.setReal, "Integer": self.s.setInteger,
                  "Boolean": self.s.setBoolean, "String": self.s.setString}[v.type]
        setter([v.valueReference], [value])

    def get(self, name):
        v = self.var[name]
        getter = {"Real": self.s.getReal, "Integer": self.s.getInteger,
                  "Boolean": self.s.getBoolean, "String": self.s.getString}[v.type]
        value = getter([v.valueReference])[0]
        if v.type == "String" and isinstance(value, bytes):
            return value.decode("utf-8")
        return bool(value) if v.type == "Boolean" else value

    def outputs(self):
        return {n: self.get(n) for n, v in self.var.items() if v.causality == "output"}

    def step(self, h):
        self.s.doStep(self.t, h)
        self.t += h


def result(obj):
    """Free every instance, report, and leave without running the native exit handlers:
    with pythonfmu FMUs and numba in one process, glibc sometimes aborts in them at exit
    ("corrupted double-linked list" freeing thread TLS in openblas's/libgfortran's
    finalizers), after all the work is done. That is not what these tests are about."""
    for fmu in reversed(INSTANCES):
        fmu.close()
    print("RESULT " + json.dumps(obj), flush=True)
    sys.stderr.flush()
    os._exit(0)
'''


def run_fmu_script(code: str, cwd: Path, timeout: float = 180.0) -> dict[str, Any]:
    """Run PRELUDE + code in a fresh interpreter in ``cwd``; return what it passed to
    ``result``."""
    env = dict(os.environ, DRILLSIM_TEST_FMU_SRC=str(FMU_SRC), DRILLSIM_FMU_QUIET="1")
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-c", PRELUDE + textwrap.dedent(code)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=timeout)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, (
        f"subprocess failed ({proc.returncode})\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    return json.loads(lines[-1][len("RESULT "):])


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from conftest import build_fmus_once

    # the pythonfmu plants (build_fmu.py --python-plants); the native ones: test_native_fmu.py.
    # Built once per run for the modules that import this fixture too (tests/conftest.py).
    out, _, _ = build_fmus_once(tmp_path_factory, "python_plant_fmus",
                                ["--python-plants", "--platforms", "linux64"], timeout=300,
                                in_out=True, systems=False)
    for name in FMUS:
        assert (out / f"{name}.fmu").is_file(), sorted(p.name for p in out.iterdir())
    return out


@pytest.fixture(scope="session")
def drillstring_dir(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """DrillString.fmu (pythonfmu) extracted once for the subprocesses."""
    target = tmp_path_factory.mktemp("drillstring_unzipped")
    with zipfile.ZipFile(fmu_dir / "DrillString.fmu") as zf:
        zf.extractall(target)
    return target


@pytest.fixture(scope="session")
def small_tuning() -> dict[str, float]:
    """Rig PI gains for SMALL_CASE, from the installed drillsim (the test process)."""
    from drillsim.case import load_case
    from drillsim.control.tuning import tune_rig
    from drillsim.physics.simulator import Simulation

    sim = Simulation(load_case(SMALL_CASE))
    tn = tune_rig(sim.model, sim.static_hook_load_n)
    return {"hoist_kp": tn.hoist_kp, "hoist_ti": tn.hoist_ti_s,
            "hook_load_bias": sim.static_hook_load_n, "max_hook_load": tn.max_hook_load_n,
            "td_kp": tn.top_drive_kp, "td_ti": tn.top_drive_ti_s,
            "torque_limit": tn.torque_limit_nm}


# --------------------------------------------------------------------------- model descriptions


@pytest.mark.parametrize("name", FMUS)
def test_model_description_validates(fmu_dir: Path, name: str) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    path = fmu_dir / f"{name}.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    units = {u.name: {d.name: d.factor for d in u.displayUnits} for u in md.unitDefinitions}
    assert md.coSimulation.canGetAndSetFMUstate
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit in units, v.name
        if v.causality == "output":
            assert v.initial == "exact", v.name
        if v.type in ("String", "Boolean"):
            assert v.variability != "continuous", v.name
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    assert "resources/drillsim/physics/simulator.py" in names
    assert "resources/drillsim_fmu_common.py" in names
    assert not any(n.endswith((".pyc", ".nbi", ".nbc")) for n in names)


def test_drillstring_ports_and_display_units(fmu_dir: Path) -> None:
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / "DrillString.fmu"))
    var = {v.name: v for v in md.modelVariables}
    expected = {
        "hook_load": ("input", "N", "lbf"), "top_drive_torque": ("input", "N.m", "ft.lbf"),
        "pump_flow": ("input", "m3/s", "gpm"), "tool_face": ("output", "deg", "deg"),
        "tool_face_mwd": ("output", "deg", "deg"), "wob": ("output", "N", "lbf"),
        "tob": ("output", "N.m", "ft.lbf"), "surface_torque": ("output", "N.m", "ft.lbf"),
        "hook_load_measured": ("output", "N", "lbf"),
        "top_drive_speed": ("output", "rad/s", "rpm"),
        "top_drive_angle": ("output", "rad", "deg"),
        "block_velocity": ("output", "m/s", "ft/h"), "block_position": ("output", "m", "ft"),
        "bit_speed": ("output", "rad/s", "rpm"), "bit_depth": ("output", "m", "ft"),
        "hole_depth": ("output", "m", "ft"), "rop": ("output", "m/s", "ft/h"),
        "motor_differential_pressure": ("output", "Pa", "psi"),
        "internal_step": ("parameter", "s", None), "mwd_update_period": ("parameter", "s", None),
        "mwd_latency": ("parameter", "s", None), "tool_face_offset": ("parameter", "deg", "deg"),
    }
    for name, (causality, unit, display) in expected.items():
        v = var[name]
        assert (v.causality, v.unit, v.displayUnit) == (causality, unit, display), name
    assert var["on_bottom"].type == "Boolean" and var["on_bottom"].causality == "output"
    assert var["case"].type == "String" and var["case"].causality == "parameter"
    assert float(var["internal_step"].start) == 1e-3
    factors = {u.name: {d.name: d.factor for d in u.displayUnits} for u in md.unitDefinitions}
    assert factors["N"]["lbf"] == pytest.approx(1 / LBF, rel=1e-12)
    assert factors["N.m"]["ft.lbf"] == pytest.approx(1 / (FT * LBF), rel=1e-12)
    assert factors["m"]["ft"] == pytest.approx(1 / FT, rel=1e-12)
    assert factors["m/s"]["ft/h"] == pytest.approx(3600 / FT, rel=1e-12)
    assert factors["rad/s"]["rpm"] == pytest.approx(1 / RPM, rel=1e-12)
    assert factors["rad"]["deg"] == pytest.approx(180 / math.pi, rel=1e-12)
    assert factors["Pa"]["psi"] == pytest.approx(1 / PSI, rel=1e-12)
    assert factors["m3/s"]["gpm"] == pytest.approx(1 / GPM, rel=1e-12)
    deg = next(u for u in md.unitDefinitions if u.name == "deg")
    assert deg.baseUnit.rad == 1 and deg.baseUnit.factor == pytest.approx(math.pi / 180)


def test_controller_ports(fmu_dir: Path) -> None:
    from fmpy import read_model_description

    ports = {
        "HoistPI": ({"block_velocity_setpoint": "m/s", "block_velocity": "m/s", "wob": "N",
                     "motor_differential_pressure": "Pa"},
                    {"hook_load": "N"}, {"kp", "ti", "hook_load_bias", "max_hook_load",
                                         "max_wob", "max_motor_differential_pressure",
                                         "limit_kp", "limit_ti", "wob_per_pressure"}),
        "TopDrivePI": ({"top_drive_speed_setpoint": "rad/s", "top_drive_speed": "rad/s"},
                       {"top_drive_torque": "N.m"}, {"kp", "ti", "torque_limit"}),
        "ToolFaceController": (
            {"tool_face_setpoint": "deg", "tool_face_mwd": "deg", "top_drive_angle": "rad",
             "tool_face_active": None, "plant_gain_in": "1", "dead_time_in": "s",
             "time_constant_in": "s", "motor_differential_pressure": "Pa"},
            {"top_drive_speed_setpoint": "rad/s", "moving": None, "retunes": None},
            {"dead_time", "time_constant", "gain", "deadband", "mwd_latency",
             "retune_tolerance", "reactive_gain"}),
        "ToolFaceTuner": (
            {"bit_depth": "m", "hole_depth": "m", "rop_setpoint": "m/s", "mu_open": "1",
             "mu_cased": "1", "mu_open_sd": "1", "mu_cased_sd": "1", "sliding": None},
            {"plant_gain": "1", "dead_time": "s", "time_constant": "s", "retunes": None,
             "tests_done": None, "tests_failed": None, "outside_map": None},
            {"tau_map", "policy", "background", "case", "hysteresis", "max_mu_sd"}),
        "Schedule": ({}, {"block_velocity_setpoint": "m/s", "top_drive_speed_setpoint": "rad/s",
                          "pump_flow": "m3/s", "tool_face_setpoint": "deg",
                          "tool_face_active": None}, {"table"}),
    }
    for name, (inputs, outputs, params) in ports.items():
        md = read_model_description(str(fmu_dir / f"{name}.fmu"))
        got = {c: {v.name: v.unit for v in md.modelVariables if v.causality == c}
               for c in ("input", "output", "parameter")}
        assert got["input"] == inputs, name
        assert got["output"] == outputs, name
        assert params <= set(got["parameter"]), name


# --------------------------------------------------------------------------- loading elsewhere

CASE_TOML = """\
[well]
survey = "vertical"
hole_depth_ft = 1100
[string]
components = "static_1000ft"
[mwd]
update_period_s = 2.0
latency_s = 1.0
"""


def test_drillstring_from_another_folder(fmu_dir: Path, tmp_path: Path) -> None:
    """Fresh extraction (cold numba cache), a case path relative to the working directory,
    parameters left to the case, the bundled drillsim."""
    (tmp_path / "my_case.toml").write_text(CASE_TOML, encoding="utf-8")
    res = run_fmu_script(f"""
        f = Fmu({str(fmu_dir / 'DrillString.fmu')!r}, {{"case": "my_case.toml"}})
        import drillsim
        init = f.outputs()
        params = {{n: f.get(n) for n in ("internal_step", "mwd_update_period", "mwd_latency")}}
        f.set("hook_load", init["static_hook_load"])
        t0 = time.perf_counter()
        for _ in range(100):
            f.step(0.01)
        step_s = (time.perf_counter() - t0) / 100
        result({{"init": init, "after": f.outputs(), "params": params, "log": LOG,
                 "drillsim": drillsim.__file__, "unzip": f.dir,
                 "instantiate_s": f.instantiate_s, "init_s": f.init_s, "step_s": step_s}})
    """, cwd=tmp_path)
    assert Path(res["drillsim"]).is_relative_to(Path(res["unzip"]).resolve()) or \
        res["drillsim"].startswith(res["unzip"])
    assert [m for m in res["log"] if m[0] >= 2] == []
    init, after = res["init"], res["after"]
    # valid right after initialization: the string hangs at rest off bottom
    assert init["hook_load_measured"] > 0 and init["static_hook_load"] > init["hook_load_measured"]
    assert init["bit_depth"] == pytest.approx(1000 * FT, rel=1e-3)
    assert init["hole_depth"] == pytest.approx(1100 * FT)
    assert init["on_bottom"] is False and init["wob"] == 0.0
    # held at the static hook load it stays at rest
    assert abs(after["block_velocity"]) < 1e-6
    assert after["hook_load_measured"] == pytest.approx(init["hook_load_measured"], rel=1e-6)
    assert all(math.isfinite(v) for v in after.values() if not isinstance(v, bool))
    # unset parameters read back as the case's values
    assert res["params"] == {"internal_step": 1e-3, "mwd_update_period": 2.0, "mwd_latency": 1.0}
    print(f"\nDrillString: instantiate {res['instantiate_s']:.2f} s, initialize (case, model, "
          f"numba compile) {res['init_s']:.2f} s, doStep(10 ms) {1e3 * res['step_s']:.3f} ms")


def test_defaults_file_presets_parameters(drillstring_dir: Path, tmp_path: Path) -> None:
    """resources/drillsim_fmu_defaults.json presets parameters as if the master set them
    (how String parameters reach the FMU through masters without String support)."""
    import shutil

    unzipped = tmp_path / "preset"
    shutil.copytree(drillstring_dir, unzipped)
    defaults = unzipped / "resources" / "drillsim_fmu_defaults.json"
    data = json.loads(defaults.read_text())
    data["DrillString"] = {"case": SMALL_CASE, "mwd_update_period": 3.0}
    defaults.write_text(json.dumps(data))
    res = run_fmu_script(f"""
        f = Fmu({str(unzipped)!r})
        f.step(0.01)
        result({{n: f.get(n) for n in ("case", "mwd_update_period", "mwd_latency",
                                       "hole_depth")}})
    """, cwd=tmp_path)
    assert res["case"] == SMALL_CASE
    assert res["mwd_update_period"] == 3.0  # preset
    assert res["mwd_latency"] == 5.0  # not preset: the case's (default) value
    assert res["hole_depth"] == pytest.approx(5100 * FT)


CONTROLLER_SCRIPTS = {
    "HoistPI": """
        f = Fmu(PATH, {"kp": 1000.0, "ti": 2.0, "hook_load_bias": 5e5, "max_hook_load": 1e6})
        first = f.get("hook_load")
        f.set("block_velocity_setpoint", 0.1); f.set("block_velocity", 0.0)
        f.step(0.01)
        # slower than wanted -> less hook load: bias - kp (e + e dt / ti)
        result({"first": first, "out": f.get("hook_load"),
                "expected": 5e5 - 1000.0 * (0.1 + 0.1 * 0.01 / 2.0)})
    """,
    "HoistPI_limits": """
        import math
        p = {"kp": 1000.0, "ti": 2.0, "hook_load_bias": 5e5, "max_hook_load": 1e6,
             "max_wob": 0.0, "max_motor_differential_pressure": 3e6, "limit_kp": 2e-6,
             "limit_ti": 5.0, "wob_per_pressure": 0.02}
        f = Fmu(PATH.replace("HoistPI_limits", "HoistPI"), p)
        from drillsim.control.blocks import DrillingLimits, HoistPI  # the FMU's own copy
        law = HoistPI(1000.0, 2.0, hook_load_bias_n=5e5, max_hook_load_n=1e6)
        free = HoistPI(1000.0, 2.0, hook_load_bias_n=5e5, max_hook_load_n=1e6)
        lim = DrillingLimits(math.inf, 3e6, 2e-6, 5.0, 0.02)
        out, expected, unlimited = [], [], []
        for k, dp in enumerate([1e6, 3.5e6, 4e6, 3.2e6, 2e6, 1e6]):  # over the limit, back
            for name, value in (("block_velocity_setpoint", 0.01), ("block_velocity", 0.008),
                                ("wob", 5e4), ("motor_differential_pressure", dp)):
                f.set(name, value)
            f.step(0.1)
            out.append(f.get("hook_load"))
            expected.append(law.step(lim.step(0.01, 5e4, dp, 0.1), 0.008, 0.1))
            unlimited.append(free.step(0.01, 0.008, 0.1))
        result({"first": 5e5, "out": out, "expected": expected, "unlimited": unlimited})
    """,
    "ToolFaceController_reactive": """
        p = {"dead_time": 20.0, "time_constant": 100.0, "mwd_latency": 5.0,
             "mwd_update_period": 20.0, "reactive_gain": -1.45e-5}
        f = Fmu(PATH.replace("ToolFaceController_reactive", "ToolFaceController"), p)
        from drillsim.control.blocks import ToolFaceController  # the FMU's own copy
        from drillsim.control.toolface_design import FopdtPlant, design_tool_face
        design = design_tool_face(FopdtPlant(20.0, 100.0, 1.0), mwd_period_s=20.0,
                                  mwd_latency_s=5.0)
        law = ToolFaceController.from_design(design, reactive_gain_deg_per_pa=-1.45e-5)
        blind = ToolFaceController.from_design(design)
        out, expected, unfed = [], [], []
        for k in range(300):  # 30 s: ΔP 2 MPa from 1 s, one MWD sample (value 0) at 25 s
            mwd = 0.0 if k >= 250 else float("nan")
            dp = 2.0e6 if k >= 10 else 0.0
            for name, value in (("tool_face_setpoint", 0.0), ("tool_face_mwd", mwd),
                                ("top_drive_angle", 0.0), ("motor_differential_pressure", dp)):
                f.set(name, value)
            f.step(0.1)
            out.append(f.get("top_drive_speed_setpoint"))
            expected.append(law.step(0.0, mwd, 0.0, 0.1, motor_differential_pa=dp))
            unfed.append(blind.step(0.0, mwd, 0.0, 0.1))
        result({"first": 0.0, "out": out, "expected": expected, "unfed": unfed})
    """,
    "TopDrivePI": """
        f = Fmu(PATH, {"kp": 5000.0, "ti": 0.8, "torque_limit": 4e4})
        first = f.get("top_drive_torque")
        f.set("top_drive_speed_setpoint", 2.0); f.set("top_drive_speed", 0.0)
        f.step(0.01)
        result({"first": first, "out": f.get("top_drive_torque"),
                "expected": 5000.0 * (2.0 + 2.0 * 0.01 / 0.8)})
    """,
    "ToolFaceController": """
        f = Fmu(PATH, {"dead_time": 2.0, "time_constant": 5.0, "mwd_latency": 0.0})
        first = f.get("top_drive_speed_setpoint")
        f.set("tool_face_setpoint", 90.0); f.set("tool_face_mwd", 10.0)
        f.set("top_drive_angle", 0.0)
        f.step(0.1)
        out1, moving = f.get("top_drive_speed_setpoint"), f.get("moving")
        f.set("tool_face_setpoint", float("nan"))  # NaN set point: control off
        f.step(0.1)
        result({"first": first, "out": out1, "moving": moving,
                "off": f.get("top_drive_speed_setpoint"), "expected": 0.0})
    """,
    "Schedule": """
        Path("sched.csv").write_text(
            "time_s,rop_ft_per_h,top_drive_rpm,flow_gpm\\n0,0,0,0\\n0.5,60,30,400\\n")
        f = Fmu(PATH, {"table": "sched.csv"})
        first = f.outputs()
        for _ in range(50):
            f.step(0.01)
        result({"first": first, "out": f.outputs(), "expected": None})
    """,
}


@pytest.mark.parametrize("name", sorted(CONTROLLER_SCRIPTS))
def test_controller_from_another_folder(fmu_dir: Path, tmp_path: Path, name: str) -> None:
    code = f"PATH = {str(fmu_dir / (name + '.fmu'))!r}\n" + textwrap.dedent(
        CONTROLLER_SCRIPTS[name])
    code += "\nimport drillsim\nassert drillsim.__file__.startswith(f.dir), drillsim.__file__\n"
    res = run_fmu_script(code, cwd=tmp_path)
    if name == "Schedule":
        first = res["first"]
        # no tool-face column: "off" is a Boolean, the set point holds 0 (never NaN)
        assert first.pop("tool_face_active") in (False, 0)
        assert first == {"block_velocity_setpoint": 0.0, "top_drive_speed_setpoint": 0.0,
                         "pump_flow": 0.0, "tool_face_setpoint": 0.0}
        out = res["out"]
        assert out["block_velocity_setpoint"] == pytest.approx(60 * FT / 3600)
        assert out["top_drive_speed_setpoint"] == pytest.approx(30 * RPM)
        assert out["pump_flow"] == pytest.approx(400 * GPM)
    elif name == "ToolFaceController":
        assert res["first"] == 0.0
        assert res["out"] > 0.0 and res["moving"] is True
        assert res["off"] == 0.0
    else:  # HoistPI_limits: the autodriller's limits, step for step the law's
        assert res["out"] == pytest.approx(res["expected"], rel=1e-12)
        if name == "ToolFaceController_reactive":  # at the sample it turns right at once
            assert max(res["out"]) > 0.0 and max(map(abs, res["unfed"])) == 0.0
        if name == "HoistPI_limits":  # below the limit as the plain PI, over it not
            assert res["out"][0] == res["unlimited"][0]
            assert res["out"][1] > res["unlimited"][1]  # a slower set point: more hook load
        assert res["first"] == (5e5 if name.startswith("HoistPI") else 0.0)


# --------------------------------------------------------------------------- closed loop


def test_closed_loop_reaches_60_rpm(fmu_dir: Path, drillstring_dir: Path, tmp_path: Path,
                                    small_tuning: dict[str, float]) -> None:
    """DrillString + TopDrivePI + HoistPI, 10 ms communication step, Gauss-Seidel order."""
    g = small_tuning
    res = run_fmu_script(f"""
        g = {g!r}
        ds = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}}, name="plant")
        td = Fmu({str(fmu_dir / 'TopDrivePI.fmu')!r},
                 {{"kp": g["td_kp"], "ti": g["td_ti"], "torque_limit": g["torque_limit"]}})
        ho = Fmu({str(fmu_dir / 'HoistPI.fmu')!r},
                 {{"kp": g["hoist_kp"], "ti": g["hoist_ti"],
                   "hook_load_bias": ds.get("static_hook_load"),
                   "max_hook_load": g["max_hook_load"]}})
        h, sp = 0.01, 60 * 2 * math.pi / 60
        td.set("top_drive_speed_setpoint", sp)
        ho.set("block_velocity_setpoint", 0.0)
        speeds, blocks = [], []
        for k in range(300):
            ds.set("hook_load", ho.get("hook_load"))
            ds.set("top_drive_torque", td.get("top_drive_torque"))
            ds.step(h)
            td.set("top_drive_speed", ds.get("top_drive_speed")); td.step(h)
            ho.set("block_velocity", ds.get("block_velocity")); ho.step(h)
            speeds.append(ds.get("top_drive_speed")); blocks.append(ds.get("block_velocity"))
        result({{"speeds": speeds, "blocks": blocks, "log": LOG,
                 "bias": ds.get("static_hook_load")}})
    """, cwd=tmp_path)
    assert [m for m in res["log"] if m[0] >= 2] == []
    assert res["bias"] == pytest.approx(g["hook_load_bias"], rel=1e-12)
    rpm = [v / RPM for v in res["speeds"]]
    last = rpm[-50:]  # the last 0.5 s
    assert sum(last) / len(last) == pytest.approx(60.0, abs=3.0)
    assert max(abs(v - 60.0) for v in last) < 6.0
    assert max(abs(v) for v in res["blocks"]) < 0.05  # the hoist holds the block


# --------------------------------------------------------------------------- errors


def test_nan_input_is_an_error_not_a_crash(drillstring_dir: Path, tmp_path: Path) -> None:
    res = run_fmu_script(f"""
        from fmpy.fmi1 import FMICallException
        f = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}}})
        f.set("hook_load", f.get("static_hook_load"))
        f.step(0.01)
        before = f.outputs()
        f.set("hook_load", float("nan"))
        status = None
        try:
            f.step(0.01)
        except FMICallException as exc:
            status = exc.status  # (Fmu.step advanced f.t only on success)
        unchanged = f.outputs() == before
        f.set("pump_flow", -0.01); f.set("hook_load", f.get("static_hook_load"))
        status_flow = None
        try:
            f.step(0.01)
        except FMICallException as exc:
            status_flow = exc.status
        f.set("pump_flow", 0.0)
        f.step(0.01)  # good inputs again: the FMU goes on
        result({{"status": status, "status_flow": status_flow, "log": LOG,
                 "unchanged": unchanged, "alive": True}})
    """, cwd=tmp_path)
    assert res["status"] in (2, 3)  # fmi2Discard (pythonfmu cannot return fmi2Error here)
    assert res["status_flow"] in (2, 3)
    errors = [m[2] for m in res["log"] if m[0] == 3]
    assert any("hook_load" in m and "nan" in m for m in errors), res["log"]
    assert any("pump_flow" in m and ">= 0" in m for m in errors), res["log"]
    assert not any(m[0] == 4 for m in res["log"])
    assert res["unchanged"] and res["alive"]


def test_missing_case_is_an_error_at_initialization(drillstring_dir: Path,
                                                    tmp_path: Path) -> None:
    res = run_fmu_script(f"""
        from fmpy.fmi1 import FMICallException
        f = Fmu({str(drillstring_dir)!r}, {{"case": "no/such/100%s_case.toml"}})
        init_log = list(LOG)
        status = None
        try:
            f.step(0.01)
        except FMICallException as exc:
            status = exc.status
        f.close()
        result({{"init_log": init_log, "log": LOG, "status": status}})
    """, cwd=tmp_path)
    init_errors = [m[2] for m in res["init_log"] if m[0] == 3]
    assert len(init_errors) == 1
    assert "parameter case" in init_errors[0] and "no/such/100%s_case.toml" in init_errors[0]
    assert "no such case file" in init_errors[0]
    assert res["status"] == 2  # every later doStep is refused, with the reason
    assert "refused" in res["log"][-1][2] and "100%s_case.toml" in res["log"][-1][2]
    assert not any(m[0] == 4 for m in res["log"])


def test_invalid_case_and_parameter_errors(drillstring_dir: Path, fmu_dir: Path,
                                           tmp_path: Path) -> None:
    (tmp_path / "bad.toml").write_text('[well]\nsurvey = "vertical"\nbogus_key = 1\n'
                                       '[string]\ncomponents = "static_1000ft"\n')
    res = run_fmu_script(f"""
        Fmu({str(drillstring_dir)!r}, {{"case": "bad.toml"}}, name="bad_case")
        Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}, "internal_step": -1.0}},
            name="bad_step")
        Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}, "mwd_update_period": 0.0}},
            name="bad_mwd")
        Fmu({str(fmu_dir / 'TopDrivePI.fmu')!r}, {{"kp": -1.0}}, name="bad_kp")
        Fmu({str(fmu_dir / 'Schedule.fmu')!r}, {{"table": "nope.csv"}}, name="bad_table")
        result({{"log": LOG}})
    """, cwd=tmp_path)
    errors = {m[1]: m[2] for m in res["log"] if m[0] == 3}
    assert "well.bogus_key" in errors["bad_case"]
    assert "internal_step" in errors["bad_step"]
    assert "mwd_update_period" in errors["bad_mwd"]
    assert "kp" in errors["bad_kp"]
    assert "table" in errors["bad_table"] and "nope.csv" in errors["bad_table"]
    assert not any(m[0] == 4 for m in res["log"])


# --------------------------------------------------------------------------- state


def test_state_rollback_is_bit_for_bit(drillstring_dir: Path, fmu_dir: Path,
                                       tmp_path: Path) -> None:
    """get state, step, set state, step again: identical outputs (also through serialization,
    and for a controller); and the FMU adds nothing to drillsim's own Simulation."""
    res = run_fmu_script(f"""
        f = Fmu({str(drillstring_dir)!r}, {{"case": {SMALL_CASE!r}, "mwd_update_period": 0.2,
                                            "mwd_latency": 0.05, "tool_face_offset": 30.0}})
        hook = f.get("static_hook_load") - 2e4
        def drive(n):
            rows = []
            for k in range(n):
                f.set("hook_load", hook); f.set("top_drive_torque", 9000.0)
                f.set("pump_flow", 0.02)
                f.step(0.01)
                rows.append(f.outputs())
            return rows
        drive(50)
        state, t_state = f.s.getFMUstate(), f.t
        first = drive(60)
        f.s.setFMUstate(state); f.t = t_state
        again = drive(60)
        blob = f.s.serializeFMUstate(state)
        f.s.setFMUstate(f.s.deSerializeFMUstate(blob)); f.t = t_state
        serial = drive(60)
        f.s.freeFMUstate(state)

        # the same run with drillsim directly (the bundled package the FMU imported)
        from drillsim.case import load_case
        from drillsim.physics.simulator import Simulation
        from drillsim.physics.telemetry import MwdTelemetry
        case = load_case({SMALL_CASE!r}).with_overrides({{"mwd.tool_face_offset_deg": 30.0}})
        sim = Simulation(case, dt=1e-3)
        mwd = MwdTelemetry(0.2, 0.05, initial_deg=sim.tool_face_deg())
        mwd.step(0.0, sim.tool_face_deg())
        direct, t = [], 0.0
        for k in range(110):
            out = sim.step(hook, 9000.0, 0.02, 0.01)
            t += 0.01
            direct.append(dict(out, tool_face_mwd=mwd.step(t, out["tool_face"])))

        c = Fmu({str(fmu_dir / 'TopDrivePI.fmu')!r}, {{"kp": 5000.0, "ti": 0.8}})
        c.set("top_drive_speed_setpoint", 6.0)
        cs = c.s.getFMUstate()
        c_first = []
        for _ in range(5):
            c.step(0.01); c_first.append(c.get("top_drive_torque"))
        c.s.setFMUstate(cs); c.t = 0.0
        c_again = []
        for _ in range(5):
            c.step(0.01); c_again.append(c.get("top_drive_torque"))
        result({{"first": first, "again": again, "serial": serial, "direct": direct[50:],
                 "c_first": c_first, "c_again": c_again, "log": LOG}})
    """, cwd=tmp_path)
    assert [m for m in res["log"] if m[0] >= 2] == []
    first = res["first"]
    assert first[-1]["top_drive_speed"] != first[0]["top_drive_speed"]  # it moved
    assert any(r["tool_face_mwd"] != first[0]["tool_face_mwd"] for r in first)  # MWD updated
    assert res["again"] == first
    assert res["serial"] == first
    for fmu_row, sim_row in zip(first, res["direct"], strict=True):
        for key, value in sim_row.items():
            assert fmu_row[key] == value, key
    assert res["c_again"] == res["c_first"]
