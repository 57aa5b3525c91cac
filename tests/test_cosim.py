"""SSP files and the Gauss–Seidel master (drillsim.fmi.ssp, drillsim.fmi.cosim, ``drillsim cosim``).

Small pythonfmu FMUs built here (unique module names: pythonfmu FMUs sharing a module name
collide in one process) give exact expectations: a step source S, a proportional controller
C and an integrator plant P in a loop S → C → P → C. The real FMUs (``build_fmu.py``) are
built once per session and run in subprocesses (module cache and process-exit issues, see
docs/fmu_hosts.md and drillsim.fmi.cosim).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import uuid
import zipfile
from pathlib import Path

import numpy as np
import pytest

from drillsim.errors import DrillsimError
from drillsim.fmi.cosim import execution_order, run_fmpy, run_libcosim, run_system
from drillsim.fmi.ssp import PARAMETER_SET, Connection, read_ssp, write_ssp

ROOT = Path(__file__).resolve().parents[1]
TAG = uuid.uuid4().hex[:8]
H = 0.05  # communication step of the small loop
K = 5.0  # controller gain
T_ON = 0.25  # source steps 0 -> AMPLITUDE here
AMPLITUDE = 1.0

_HEADER = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class {name}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
"""


def _par(name: str, value: float) -> str:
    return (f"        self.{name} = {value!r}\n"
            f"        self.register_variable(Real({name!r}, causality=Fmi2Causality.parameter,"
            " variability=Fmi2Variability.tunable))\n")


def _inp(name: str) -> str:
    return (f"        self.{name} = 0.0\n"
            f"        self.register_variable(Real({name!r}, causality=Fmi2Causality.input))\n")


def _out(name: str) -> str:
    return (f"        self.{name} = 0.0\n"
            f"        self.register_variable(Real({name!r}, causality=Fmi2Causality.output,"
            " initial=Fmi2Initial.exact))\n")


def _module(name: str, variables: str, step: str) -> str:
    body = textwrap.indent(textwrap.dedent(step).strip(), " " * 8)
    return (_HEADER.format(name=name) + variables
            + "\n    def do_step(self, current_time, step_size):\n" + body
            + "\n        return True\n")


MODELS = {
    # source: after doStep(t, h) the output is the value at t + h
    "src": (_par("t_on", T_ON) + _par("amplitude", AMPLITUDE) + _out("r"),
            "self.r = self.amplitude if current_time + step_size >= self.t_on - 1e-12 "
            "else 0.0"),
    # P controller; refuses absurd measurements with a logged error (fmi2Discard)
    "pctl": (_par("k", K) + _inp("setpoint") + _inp("measurement") + _out("u"),
             """
             if abs(self.measurement) > 1e6:
                 self.log(f"measurement {self.measurement:g} out of range", Fmi2Status.error)
                 return False
             self.u = self.k * (self.setpoint - self.measurement)
             """),
    # a controller designer's replacement: same ports, twice the gain
    "pctl2": (_par("k", K) + _par("extra", 1.0) + _inp("setpoint") + _inp("measurement")
              + _out("u"),
              "self.u = 2.0 * self.k * (self.setpoint - self.measurement)"),
    # wrong port names for the controller
    "badctl": (_inp("sp") + _inp("y") + _out("u"), "self.u = self.sp - self.y"),
    # integrator plant x' = u (explicit over the step, input held)
    "integ": (_inp("u") + _out("x"), "self.x = self.x + step_size * self.u"),
}


def _add_units(fmu: Path, out: Path, units: dict[str, str]) -> Path:
    """A copy of ``fmu`` whose Real variables ``units`` declare a unit (with UnitDefinitions)."""
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                defs = ET.Element("UnitDefinitions")
                for u in sorted(set(units.values())):
                    ET.SubElement(defs, "Unit", {"name": u})
                root.insert(1, defs)
                for sv in root.iter("ScalarVariable"):
                    if sv.get("name") in units:
                        sv.find("Real").set("unit", units[sv.get("name")])
                data = ET.tostring(root, encoding="utf-8", xml_declaration=True)
            dst.writestr(item, data)
    return out


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The small FMUs, built once (module names unique to this session)."""
    from pythonfmu import FmuBuilder

    folder = tmp_path_factory.mktemp("tiny_fmus")
    built = {}
    for key, (variables, step) in MODELS.items():
        name = f"cosim_{key}_{TAG}"
        script = folder / f"{name}.py"
        script.write_text(_module(name, variables, step), encoding="utf-8")
        built[key] = Path(FmuBuilder.build_FMU(script, dest=folder))
    built["integ_m"] = _add_units(built["integ"], folder / "integ_m.fmu", {"x": "m", "u": "m/s"})
    built["pctl_s"] = _add_units(built["pctl"], folder / "pctl_s.fmu",
                                 {"measurement": "s", "setpoint": "m", "u": "m/s"})
    built["pctl_m"] = _add_units(built["pctl"], folder / "pctl_m.fmu",
                                 {"measurement": "m", "setpoint": "m", "u": "m/s"})
    return built


LOOP = [("S", "r", "C", "setpoint"), ("P", "x", "C", "measurement"), ("C", "u", "P", "u")]


def _loop(fmus, path: Path, controller: str = "pctl", plant: str = "integ", **kw) -> Path:
    comps = {"S": fmus["src"], "C": fmus[controller], "P": fmus[plant]}
    return write_ssp(path, comps, kw.pop("connections", LOOP),
                     kw.pop("parameters", {"C.k": K, "S.t_on": T_ON}),
                     stop_time=kw.pop("stop_time", 2.0), step=H, **kw)


def _recurrence(n: int, gain: float, delay: int) -> np.ndarray:
    """x_{k+1} = x_k + H·gain·(r_{k-d} − x_{k-d}): the sampled loop, d extra steps of delay
    (r_k = the source at t_k)."""
    t = H * np.arange(n + 1)
    r = np.where(t >= T_ON - 1e-12, AMPLITUDE, 0.0)
    x = np.zeros(n + 1)
    for k in range(n):
        j = k - delay
        x[k + 1] = x[k] + (H * gain * (r[j] - x[j]) if j >= 0 else 0.0)
    return x


# =========================================================================== SSP files


def test_write_read_roundtrip(fmus, tmp_path):
    from fmpy.ssp.ssd import read_ssd, read_ssv

    path = _loop(fmus, tmp_path / "loop.ssp", parameters={"C.k": K, "S.t_on": T_ON,
                                                          "S.amplitude": 2.5})
    system = read_ssp(path)
    assert list(system.components) == ["S", "C", "P"]
    assert all(src.startswith("resources/") and src.endswith(".fmu")
               for src in system.components.values())
    assert system.connections == [Connection(*c) for c in LOOP]
    assert system.parameters == {"C.k": K, "S.t_on": T_ON, "S.amplitude": 2.5}
    assert (system.start_time, system.stop_time, system.step) == (0.0, 2.0, H)
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        ssd = zf.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", PARAMETER_SET} <= names
    assert ssd.count("startElement=") == ssd.count("endElement=") == len(LOOP)
    assert "xmlns:ssd=\"http://ssp-standard.org/SSP1/SystemStructureDescription\"" in ssd
    # fmpy validates both against the SSP 1.0 schemas
    assert read_ssd(str(path), validate=True).system.name == "loop"
    pset = read_ssv(str(path), resource=PARAMETER_SET, validate=True)
    assert {p.name: float(p.value) for p in pset.parameters} == system.parameters


def test_write_ssp_checks_names_and_causality(fmus, tmp_path):
    with pytest.raises(DrillsimError, match="unknown component 'Nope'"):
        _loop(fmus, tmp_path / "a.ssp", connections=[*LOOP, ("Nope", "y", "C", "setpoint")])
    with pytest.raises(DrillsimError, match="has no variable 'xx'"):
        _loop(fmus, tmp_path / "b.ssp", connections=[("P", "xx", "C", "measurement")])
    with pytest.raises(DrillsimError, match="not an output"):
        _loop(fmus, tmp_path / "c.ssp", connections=[("C", "setpoint", "P", "u")])
    with pytest.raises(DrillsimError, match="already driven"):
        _loop(fmus, tmp_path / "d.ssp", connections=[*LOOP, ("S", "r", "P", "u")])
    with pytest.raises(DrillsimError, match="C.u"):
        _loop(fmus, tmp_path / "e.ssp", parameters={"C.u": 1.0})
    assert not list(tmp_path.glob("*.ssp"))  # nothing half-written


# =========================================================================== ordering


def test_execution_order_sources_plant_then_controllers():
    rig = [Connection(*c) for c in (
        ("Schedule", "v_sp", "HoistPI", "v_sp"), ("DS", "v", "HoistPI", "v"),
        ("HoistPI", "hook", "DS", "hook"), ("Schedule", "w_sp", "TopDrivePI", "w_sp"),
        ("DS", "w", "TopDrivePI", "w"), ("TopDrivePI", "torque", "DS", "torque"),
        ("Schedule", "flow", "DS", "flow"))]
    comps = ["HoistPI", "TopDrivePI", "DS", "Schedule"]
    assert execution_order(comps, rig) == ["Schedule", "DS", "HoistPI", "TopDrivePI"]
    assert execution_order(comps, rig, break_at=["HoistPI"])[:2] == ["Schedule", "HoistPI"]
    # cascade: the tool-face controller feeds the top-drive PI, both after the plant
    tf = [c for c in rig if c.dst_var != "w_sp"] + [Connection(*c) for c in (
        ("DS", "tf", "TF", "tf"), ("DS", "angle", "TF", "angle"),
        ("Schedule", "tf_sp", "TF", "tf_sp"), ("TF", "w_sp", "TopDrivePI", "w_sp"))]
    order = execution_order([*comps, "TF"], tf)
    assert order[:2] == ["Schedule", "DS"]
    assert order.index("TF") < order.index("TopDrivePI")
    # a chain without cycles is plain topological order
    chain = [Connection("A", "y", "B", "u"), Connection("B", "y", "C", "u")]
    assert execution_order(["C", "B", "A"], chain) == ["A", "B", "C"]


# =========================================================================== the master


def test_gauss_seidel_adds_no_delay_jacobi_adds_one_step(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "loop.ssp")
    gs = run_system(path)
    ja = run_system(path, method="jacobi")
    n = len(gs["time"]) - 1
    assert n == 40
    np.testing.assert_allclose(gs["time"], H * np.arange(n + 1), atol=1e-12)
    # Gauss–Seidel: the plant integrates the control computed from the state at t_k
    np.testing.assert_allclose(gs["P.x"], _recurrence(n, K, delay=0), atol=1e-12)
    # Jacobi: one more communication step in the loop
    np.testing.assert_allclose(ja["P.x"], _recurrence(n, K, delay=1), atol=1e-12)
    first_gs = np.argmax(gs["P.x"] > 0)
    first_ja = np.argmax(ja["P.x"] > 0)
    assert first_ja - first_gs == 1
    # every connected variable, both ends; an input holds what it was last set to
    assert set(gs) == {"time", "S.r", "C.setpoint", "P.x", "C.measurement", "C.u", "P.u"}
    np.testing.assert_array_equal(gs["C.measurement"][1:], gs["P.x"][1:])  # after the plant
    np.testing.assert_array_equal(gs["P.u"][1:], gs["C.u"][:-1])  # the previous step's
    np.testing.assert_array_equal(ja["C.measurement"][1:], ja["P.x"][:-1])


def test_fmpy_and_libcosim_run_the_same_file_as_jacobi(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "loop.ssp")
    ja = run_system(path, method="jacobi")
    fm = run_fmpy(path)
    lc = run_libcosim(path)
    for other in (fm, lc):
        np.testing.assert_allclose(other["time"], ja["time"][1:], atol=1e-12)
        for key in ("S.r", "C.u", "P.x"):
            np.testing.assert_allclose(other[key], ja[key][1:], atol=1e-12, err_msg=key)


def test_parameters_and_overrides(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "loop.ssp", parameters={"C.k": 2.0, "S.t_on": T_ON})
    res = run_system(path, stop_time=1.0)
    np.testing.assert_allclose(res["P.x"], _recurrence(20, 2.0, 0), atol=1e-12)
    res = run_system(path, stop_time=1.0, overrides={"C.k": "4"})  # strings are parsed
    np.testing.assert_allclose(res["P.x"], _recurrence(20, 4.0, 0), atol=1e-12)
    with pytest.raises(DrillsimError, match="unknown component 'Q'"):
        run_system(path, overrides={"Q.k": 1.0})
    with pytest.raises(DrillsimError, match="has no variable 'kk'"):
        run_system(path, overrides={"C.kk": 1.0})
    with pytest.raises(DrillsimError, match="not a Real"):
        run_system(path, overrides={"C.k": "fast"})
    with pytest.raises(DrillsimError, match="only parameters and inputs"):
        run_system(path, overrides={"C.u": 1.0})
    with pytest.raises(DrillsimError, match="driven by connection P.x -> C.measurement"):
        run_system(path, overrides={"C.measurement": 1.0})


def test_replace_keeps_connections(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "loop.ssp")
    res = run_system(path, replace={"C": fmus["pctl2"]})
    np.testing.assert_allclose(res["P.x"], _recurrence(40, 2 * K, 0), atol=1e-12)
    with pytest.raises(DrillsimError, match=r"lacks the port\(s\) setpoint \(input\), "
                                            r"measurement \(input\)"):
        run_system(path, replace={"C": fmus["badctl"]})
    with pytest.raises(DrillsimError, match="no component 'X'"):
        run_system(path, replace={"X": fmus["pctl2"]})


def test_unknown_component_in_a_connection(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "bad.ssp", check=False,
                 connections=[("S", "r", "C", "setpoint"), ("Plant", "x", "C", "measurement"),
                              ("C", "u", "P", "u")])
    with pytest.raises(DrillsimError, match="unknown component 'Plant'"):
        run_system(path)
    path = _loop(fmus, tmp_path / "bad2.ssp", check=False,
                 connections=[*LOOP[:2], ("C", "y", "P", "u")])
    with pytest.raises(DrillsimError, match="component 'C' has no variable 'y'"):
        run_system(path)


def test_unconnected_input(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "open.ssp", connections=[LOOP[0], LOOP[2]])
    with pytest.raises(DrillsimError, match=r"unconnected input\(s\): C.measurement"):
        run_system(path)
    res = run_system(path, stop_time=0.5, overrides={"C.measurement": 0.5})  # held instead
    assert res["C.u"][-1] == pytest.approx(K * (AMPLITUDE - 0.5))


def test_causality_mismatch(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "caus.ssp", check=False,
                 connections=[*LOOP, ("C", "setpoint", "P", "u")][1:])
    with pytest.raises(DrillsimError, match="C.setpoint is a input, not an output"):
        run_system(path)


def test_unit_mismatch(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "units.ssp", controller="pctl_s", plant="integ_m")
    with pytest.raises(DrillsimError, match=r"unit mismatch: P.x is \[m\], C.measurement is "
                                            r"\[s\]"):
        run_system(path)
    ok = _loop(fmus, tmp_path / "units_ok.ssp", controller="pctl_m", plant="integ_m")
    assert run_system(ok, stop_time=0.5)["P.x"][-1] > 0
    # a unit on one side only is not checked
    half = _loop(fmus, tmp_path / "units_half.ssp", controller="pctl", plant="integ_m")
    assert run_system(half, stop_time=0.5)["P.x"][-1] > 0


def test_fmu_error_during_do_step_names_component_time_and_message(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "loop.ssp")
    # a huge set point drives the measurement past the controller's limit
    with pytest.raises(DrillsimError) as info:
        run_system(path, overrides={"S.amplitude": 1e9})
    msg = str(info.value)
    assert "component 'C'" in msg and "doStep at t = " in msg
    assert "status discard" in msg and "out of range" in msg


def test_stop_time_and_step(fmus, tmp_path):
    path = _loop(fmus, tmp_path / "loop.ssp", stop_time=None)
    with pytest.raises(DrillsimError, match="no default stop time"):
        run_system(path)
    res = run_system(path, stop_time=0.33, step=0.1)  # last step shortened to end on time
    np.testing.assert_allclose(res["time"], [0.0, 0.1, 0.2, 0.3, 0.33], atol=1e-12)
    with pytest.raises(DrillsimError, match="method"):
        run_system(path, stop_time=1, method="newton")


def test_cli_cosim(fmus, tmp_path, capsys):
    from drillsim.cli.main import main

    path = _loop(fmus, tmp_path / "loop.ssp")
    out = tmp_path / "loop.csv"
    png = tmp_path / "loop.png"
    assert main(["cosim", str(path), "-o", str(out), "--plot", str(png), "--stop-time", "1",
                 "--set", "C.k=2", "--quiet"]) == 0
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:3] == ["time", "S.r", "P.x"]
    assert len(lines) == 1 + 21
    assert png.stat().st_size > 1000
    assert "wrote" in capsys.readouterr().out
    assert main(["cosim", str(path), "--replace", f"C={fmus['pctl2']}", "-o", str(out),
                 "--quiet"]) == 0
    for argv, fragment in (
            (["--replace", "C"], "expected NAME=FILE.fmu"),
            (["--replace", f"Z={fmus['pctl2']}"], "no component 'Z'"),
            (["--set", "C.nope=1"], "has no variable 'nope'"),
            (["--replace", f"C={fmus['badctl']}"], "lacks the port(s)")):
        assert main(["cosim", str(path), "--quiet", "-o", str(out), *argv]) == 2
        err = capsys.readouterr().err
        assert fragment in err and err.count("\n") == 1, err
    assert main(["cosim", str(tmp_path / "missing.ssp")]) == 2
    assert "no such SSP file" in capsys.readouterr().err


# =========================================================================== the real FMUs

#: length of the runs that compare masters [s] (fmpy's start-up transient must decay first)
MASTERS_S = 100.0

_RUN_REAL = r"""
import os, sys
import numpy as np
from drillsim.fmi.cosim import run_system, run_fmpy, run_libcosim
from drillsim.case import load_case
from drillsim.control.runner import ClosedLoop
ssp_dir, out, stop = sys.argv[1], sys.argv[2], float(sys.argv[3])
MASTERS_S = float(sys.argv[4])
rotary = os.path.join(ssp_dir, "rotary_step.ssp")
res = {
    "gs": run_system(rotary, stop_time=stop),
    "jacobi": run_system(rotary, stop_time=stop, method="jacobi"),
    "fmpy": run_fmpy(rotary, stop_time=stop),
    "libcosim": run_libcosim(rotary, stop_time=stop),
}
rows = ClosedLoop(load_case("string1_step")).run(stop).rows
res["runner"] = {"time": np.array([r["time_s"] for r in rows]),
                 "top_drive_rpm": np.array([r["top_drive_rpm"] for r in rows]),
                 "hook_input_lbf": np.array([r["hook_input_lbf"] for r in rows])}
drill = run_system(os.path.join(ssp_dir, "drill_ahead.ssp"))
slide_ssp = os.path.join(ssp_dir, "slide_toolface.ssp")
slide = run_system(slide_ssp, record=["DrillString.tool_face", "DrillString.wob",
                                      "DrillString.surface_torque"])
# long enough for fmpy's start-up transient to decay (test_every_standard_system_...)
res["slide_jacobi"] = run_system(slide_ssp, stop_time=MASTERS_S, method="jacobi")
res["slide_libcosim"] = run_libcosim(slide_ssp, stop_time=MASTERS_S)
res["slide_fmpy"] = run_fmpy(slide_ssp, stop_time=MASTERS_S)
drill_ssp = os.path.join(ssp_dir, "drill_ahead.ssp")
res["drill_jacobi"] = run_system(drill_ssp, stop_time=MASTERS_S, method="jacobi")
res["drill_fmpy"] = run_fmpy(drill_ssp, stop_time=MASTERS_S)
res["drill_libcosim"] = run_libcosim(drill_ssp, stop_time=MASTERS_S)
rows = ClosedLoop(load_case("slide_lateral")).run(float(slide["time"][-1])).rows
res["slide_runner"] = {k: np.array([r[k] for r in rows]) for k in (
    "time_s", "tool_face_deg", "wob_lbf", "surface_torque_ftlbf")}
res["drill"] = {k: drill[k] for k in ("time", "DrillString.top_drive_speed",
                                      "DrillString.block_velocity")}
res["slide"] = {k: slide[k] for k in ("time", "ToolFaceController.top_drive_speed_setpoint",
                                      "DrillString.top_drive_angle",
                                      "ToolFaceController.tool_face_setpoint",
                                      "DrillString.tool_face", "DrillString.wob",
                                      "DrillString.surface_torque")}
np.savez(out, **{f"{m}|{k}": v for m, d in res.items() for k, v in d.items()})

"""


@pytest.fixture(scope="session")
def real_systems(tmp_path_factory) -> Path:
    """Build the five FMUs with build_fmu.py (a subprocess) and write the standard systems."""
    script = ROOT / "build_fmu.py"
    if not script.is_file():
        pytest.skip("build_fmu.py is not there yet")
    from conftest import build_fmus_once

    # every platform (the others build linux64 only); built once per run, read-only
    _, ssp_dir, names = build_fmus_once(tmp_path_factory, "standard_fmus_all", [], timeout=300)
    assert names == ["rotary_step.ssp", "drill_ahead.ssp", "slide_toolface.ssp",
                     "slide_rocking.ssp", "drill_lateral_autotune.ssp"]
    return ssp_dir


def test_standard_systems_content(real_systems):
    from drillsim.case import load_case
    from drillsim.control.tuning import tune_rig
    from drillsim.physics.model import build_model
    from drillsim.physics.simulator import Simulation

    rotary = read_ssp(real_systems / "rotary_step.ssp")
    assert set(rotary.components) == {"Schedule", "HoistPI", "TopDrivePI", "DrillString"}
    model = build_model(load_case("string1_step"))
    tn = tune_rig(model, Simulation(model).static_hook_load_n)
    assert rotary.parameters["TopDrivePI.kp"] == tn.top_drive_kp
    assert rotary.parameters["HoistPI.hook_load_bias"] == tn.hook_load_bias_n
    # the pythonfmu plant takes the case as a String parameter; a native one has it baked in
    assert rotary.parameters.get("DrillString.case", "string1_step") == "string1_step"
    assert rotary.stop_time == 40.0 and rotary.step == 0.01
    slide = read_ssp(real_systems / "slide_toolface.ssp")
    assert "ToolFaceController" in slide.components
    assert Connection("ToolFaceController", "top_drive_speed_setpoint", "TopDrivePI",
                      "top_drive_speed_setpoint") in slide.connections
    assert slide.parameters["Schedule.table"] == "slide_lateral"  # a bundled case
    assert "tool_face_deg" in load_case("slide_lateral").value("schedule", "columns")
    assert slide.parameters["ToolFaceController.dead_time"] > 0
    assert slide.parameters["ToolFaceController.time_constant"] > 0


@pytest.fixture(scope="session")
def real_results(real_systems, tmp_path_factory) -> dict[str, dict[str, np.ndarray]]:
    out = tmp_path_factory.mktemp("real") / "results.npz"
    proc = subprocess.run([sys.executable, "-c", _RUN_REAL, str(real_systems), str(out), "16",
                           str(MASTERS_S)],
                          cwd=tmp_path_factory.mktemp("cwd"), capture_output=True, text=True,
                          timeout=600, env={**os.environ, "DRILLSIM_FMU_QUIET": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    data: dict[str, dict[str, np.ndarray]] = {}
    with np.load(out) as z:
        for key in z.files:
            master, _, var = key.partition("|")
            data.setdefault(master, {})[var] = z[key]
    return data


def test_rotary_step_reaches_60_rpm_and_matches_the_standalone_runner(real_results):
    from drillsim.units import LBF, RPM

    gs = real_results["gs"]
    rpm = gs["DrillString.top_drive_speed"] / RPM
    t = gs["time"]
    assert np.all(np.abs(rpm[t < 10.0 - 1e-9]) < 1e-6)  # off bottom, at rest before 10 s
    assert rpm[-1] == pytest.approx(60.0, abs=1.5)
    assert np.max(rpm) < 75.0
    # the Gauss–Seidel order is the standalone runner's sampled loop, step for step
    run = real_results["runner"]
    np.testing.assert_allclose(np.interp(run["time"], t, rpm), run["top_drive_rpm"], atol=1e-6)
    np.testing.assert_allclose(np.interp(run["time"], t, gs["DrillString.hook_load"] / LBF),
                               run["hook_input_lbf"], rtol=1e-9)


def test_rotary_step_in_fmpy_and_libcosim(real_results):
    """Three Jacobi masters agree; Gauss–Seidel differs from them by about one step."""
    from drillsim.units import RPM

    gs, ja = real_results["gs"], real_results["jacobi"]
    key = "DrillString.top_drive_speed"
    for name in ("fmpy", "libcosim"):
        other = real_results[name]
        np.testing.assert_allclose(other["time"], ja["time"][1:], atol=1e-9)
        np.testing.assert_allclose(other[key], ja[key][1:], atol=1e-6 * RPM, err_msg=name)
        assert other[key][-1] / RPM == pytest.approx(60.0, abs=1.5)
    # one communication step of delay per connection: bounded by a few steps of change
    h = gs["time"][1] - gs["time"][0]
    rate = np.max(np.abs(np.diff(gs[key]))) / h
    diff = np.max(np.abs(ja[key] - gs[key]))
    assert 0 < diff < 4 * h * rate
    late = ja["time"] > 14.0
    assert np.max(np.abs(ja[key][late] - gs[key][late])) / RPM < 0.5
    # fmpy starts every connector at 0: the hook load is 0 over the first step, the block
    # drops, then the hoist PI catches it (libcosim and drillsim initialize the loop)
    assert np.max(np.abs(real_results["fmpy"]["DrillString.block_velocity"])) > \
        10 * np.max(np.abs(ja["DrillString.block_velocity"]))


def test_drill_ahead_and_slide_systems_run(real_results):
    from drillsim.units import LBF, RPM

    drill = real_results["drill"]
    assert drill["time"][-1] == pytest.approx(60.0)
    rpm = drill["DrillString.top_drive_speed"] / RPM
    t = drill["time"]
    assert rpm[np.searchsorted(t, 9.9)] == pytest.approx(50.0, abs=3.0)  # schedule: 50 rpm
    assert rpm[-1] == pytest.approx(60.0, abs=3.0)
    slide = real_results["slide"]
    t = slide["time"]
    sp = slide["ToolFaceController.top_drive_speed_setpoint"]
    # no top-drive move before the tool-face set point appears at 60 s
    assert np.all(sp[t < 60.0 - 1e-9] == 0.0)
    assert np.max(np.abs(sp)) > 0.0
    # sliding on bottom with WOB, the controller orients to 90 deg and holds it (±15 deg)
    wob_lbf = slide["DrillString.wob"] / LBF
    assert np.all(wob_lbf[t > 60.0] > 500.0)
    error = (slide["DrillString.tool_face"] - 90.0 + 180.0) % 360.0 - 180.0
    held = t > t[-1] - 200.0
    assert np.all(np.abs(error[held]) < 15.0), np.abs(error[held]).max()
    # Jacobi in drillsim's master and libcosim (also Jacobi) run the same file alike
    ja, lc = real_results["slide_jacobi"], real_results["slide_libcosim"]
    key = "DrillString.hook_load"
    assert np.ptp(ja[key]) > 1.0
    np.testing.assert_allclose(lc[key], ja[key][1:], atol=1e-9)


def test_fmu_loop_agrees_with_the_standalone_runner_while_sliding(real_results):
    """WOB, surface torque and tool face through the five FMUs (10 ms communication step)
    against ``drillsim run`` of the same case: within 2 % RMS of the range."""
    from drillsim.units import FTLBF, LBF

    fmu, run = real_results["slide"], real_results["slide_runner"]
    t = run["time_s"]
    pairs = {
        "wob": (fmu["DrillString.wob"] / LBF, run["wob_lbf"]),
        "surface_torque": (fmu["DrillString.surface_torque"] / FTLBF,
                           run["surface_torque_ftlbf"]),
        "tool_face": (np.degrees(np.unwrap(np.radians(fmu["DrillString.tool_face"]))),
                      np.degrees(np.unwrap(np.radians(run["tool_face_deg"])))),
    }
    for name, (a, b) in pairs.items():
        a_on_t = np.interp(t, fmu["time"], a)
        rel = np.sqrt(np.mean((a_on_t - b) ** 2)) / np.ptp(b)
        assert rel < 0.02, (name, rel)


def _fmpy_transient_s(case_name: str) -> float:
    """When fmpy's start-up transient has decayed: fmpy starts every connector at 0 (hook load
    0 over the first step: the block drops), the hoist PI catches the block within ~10 s and
    the string's axial ringing then decays at the mass-proportional damping rate α/2 of the
    case: three time constants (5 % left) after those 10 s."""
    from drillsim.case import load_case

    alpha = load_case(case_name).value("damping", "rayleigh_alpha_per_s")
    return 10.0 + 3.0 * 2.0 / alpha


def _compare_masters(real_results, name: str, case_name: str, masters: tuple[str, ...]) -> None:
    ja = real_results[f"{name}_jacobi"]
    settled = _fmpy_transient_s(case_name)
    assert settled < MASTERS_S - 10.0  # something left to compare
    for master in masters:
        other = real_results[f"{name}_{master}"]
        for key in ("DrillString.top_drive_speed", "DrillString.block_velocity"):
            # their rows start after the first step; fmpy is compared once its start-up
            # transient has decayed
            t = other["time"]
            late = t > (settled if master == "fmpy" else 0.0)
            ref = np.interp(t[late], ja["time"], ja[key])
            scale = max(np.ptp(ja[key]), 1e-6)
            assert np.max(np.abs(other[key][late] - ref)) / scale < 0.02, (name, master, key)


def test_every_standard_system_runs_unchanged_in_fmpy_and_libcosim(real_results):
    """fmpy's simulate_ssp (parameter set from the SSP, nothing patched) and libcosim run the
    drill-ahead and slide systems as drillsim's master does in Jacobi order."""
    _compare_masters(real_results, "slide", "slide_lateral", ("fmpy", "libcosim"))
    _compare_masters(real_results, "drill", "drill_ahead", ("libcosim",))


@pytest.mark.xfail(strict=True, reason="drill_ahead on bottom keeps a sustained axial "
                   "oscillation (WOB loop and axial stick-slip, docs/analysis.md): fmpy's "
                   "zero start moves its phase and the difference does not decay (block "
                   "velocity 7.6 % of range at 100 s); an open issue")
def test_drill_ahead_in_fmpy_after_its_start_transient(real_results):
    _compare_masters(real_results, "drill", "drill_ahead", ("fmpy",))
