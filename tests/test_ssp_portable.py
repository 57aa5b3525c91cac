"""Portable SSPs and FMU ports (issue 12, deliverables 4 and 5).

- No FMU output is ever NaN: the standard systems run a short time in ``drillsim cosim``
  with every Real output of every component recorded, all finite; "no tool-face control"
  is the Schedule's Boolean ``tool_face_active``.
- The controller and plant FMUs declare their ModelStructure output dependencies (none:
  every output is computed in doStep from the previous communication point's inputs).
- The SSPs carry one system-level parameter set and OMSimulator's fixed-step master
  annotation; OMSimulator 2.1.3 (a C++ master; its tarball from ``$DRILLSIM_OMSIMULATOR``)
  runs the stock ``slide_toolface.ssp`` and ``rotary_step.ssp`` unchanged, with no
  algebraic loop, and ends where ``drillsim cosim`` ends.

The FMUs are built once per test run (build_fmu.py in a subprocess, tests/conftest.py);
every run that loads pythonfmu FMUs happens in a subprocess (module cache, exit-time aborts:
docs/fmu_hosts.md).
"""

from __future__ import annotations

import csv
import os
import site
import subprocess
import sys
import sysconfig
import tarfile
import warnings
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from drillsim.fmi.ssp import NS, PARAMETER_SET, PARAMETER_SET_NAME, read_ssp

ROOT = Path(__file__).resolve().parents[1]
OMS_TARBALL = Path(os.environ.get("DRILLSIM_OMSIMULATOR", ROOT.parent / "shared" / "tools"
                                  / "omsimulator-2.1.3-linux64.tar.xz"))
SYSTEMS = ("rotary_step.ssp", "drill_ahead.ssp", "slide_toolface.ssp", "slide_rocking.ssp",
           "drill_lateral_autotune.ssp")
#: pythonfmu 0.7.0's known exit-time abort (docs/fmu_hosts.md): tolerated only after a complete run
EXIT_ABORTS = ("corrupted double-linked list", "corrupted unsorted chunks", "free(): ")


@pytest.fixture(scope="module")
def built(standard_fmus_linux64) -> tuple[Path, Path]:
    """(FMU folder, SSP folder): build_fmu.py's FMUs (linux64; every platform: test_cosim)
    and the standard systems, the run's shared build (tests/conftest.py; read-only)."""
    fmu_dir, ssp_dir, names = standard_fmus_linux64
    assert names == list(SYSTEMS)
    return fmu_dir, ssp_dir


# =========================================================================== ModelStructure


def test_every_output_declares_no_direct_feedthrough(built):
    fmu_dir, _ = built
    fmus = sorted(fmu_dir.glob("*.fmu"))
    assert {"Schedule.fmu", "HoistPI.fmu", "TopDrivePI.fmu", "ToolFaceController.fmu",
            "TorqueRocking.fmu", "DrillString.fmu"} <= {f.name for f in fmus}
    for fmu in fmus:
        with zipfile.ZipFile(fmu) as zf:
            md = ET.fromstring(zf.read("modelDescription.xml"))
        variables = md.find("ModelVariables").findall("ScalarVariable")
        outputs = [i for i, sv in enumerate(variables, start=1)
                   if sv.get("causality") == "output"]
        assert outputs, fmu.name
        structure = md.find("ModelStructure")
        unknowns = structure.findall("Outputs/Unknown")
        # every output once, in ModelVariables order, and nothing else
        assert [int(u.get("index")) for u in unknowns] == outputs, fmu.name
        for u in unknowns:
            name = variables[int(u.get("index")) - 1].get("name")
            # present and empty: FMI 2.0 reads a missing attribute as "every input"
            assert u.get("dependencies") == "", (fmu.name, name)
        # InitialUnknowns: every output whose initial is not "exact" (the pythonfmu blocks'
        # are exact; the native plant's are calculated), none depending on an input
        calculated = [i for i in outputs if variables[i - 1].get("initial") != "exact"]
        initial = {int(u.get("index")): u.get("dependencies")
                   for u in structure.findall("InitialUnknowns/Unknown")}
        assert set(calculated) <= set(initial), fmu.name
        inputs = {i for i, sv in enumerate(variables, start=1) if sv.get("causality") == "input"}
        for index, deps in initial.items():
            assert deps is not None, (fmu.name, index)
            assert not {int(d) for d in deps.split()} & inputs, (fmu.name, index)


# =========================================================================== the SSP files


def test_one_system_level_parameter_set_and_the_omsimulator_annotation(built):
    from fmpy.ssp.ssd import read_ssd

    fmu_dir, ssp_dir = built
    with zipfile.ZipFile(fmu_dir / "DrillString.fmu") as zf:
        native = b'name="case"' not in zf.read("modelDescription.xml")
    name_case = {"rotary_step.ssp": "string1_step", "drill_ahead.ssp": "operating_parameters",
                 "slide_toolface.ssp": "slide_lateral", "slide_rocking.ssp": "slide_lateral",
                 "drill_lateral_autotune.ssp": "drill_lateral_autotune"}
    #: Schedule.table: the bundled case, or a table the SSP carries in the Schedule's resources
    name_table = {**name_case,
                  "drill_lateral_autotune.ssp": "resources/drill_lateral_autotune_stand.csv"}
    for name in SYSTEMS:
        path = ssp_dir / name
        system = read_ssp(path)
        with zipfile.ZipFile(path) as zf:
            ssd = ET.fromstring(zf.read("SystemStructure.ssd"))
            ssv = ET.fromstring(zf.read(PARAMETER_SET))
        sys_el = ssd.find("ssd:System", NS)
        # the binding is the System's first child (SSP 1.0 order) and names the one SSV
        first = list(sys_el)[0]
        assert first.tag == f"{{{NS['ssd']}}}ParameterBindings", name
        bindings = first.findall("ssd:ParameterBinding", NS)
        assert [b.get("source") for b in bindings] == [PARAMETER_SET], name
        assert ssv.get("name") == PARAMETER_SET_NAME
        values = {}
        for p in ssv.findall("ssv:Parameters/ssv:Parameter", NS):
            comp, _, var = p.get("name").partition(".")
            assert comp in system.components and var, (name, p.get("name"))
            assert p.find("ssv:String", NS) is None, (name, p.get("name"))
            values[p.get("name")] = p[0].get("value")
        assert "HoistPI.kp" in values and "TopDrivePI.ti" in values
        # components: their share inline (libcosim), in sets of the same name, same values
        for comp in sys_el.findall("ssd:Elements/ssd:Component", NS):
            for ps in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding/"
                                   "ssd:ParameterValues/ssv:ParameterSet", NS):
                assert ps.get("name") == PARAMETER_SET_NAME
                for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
                    key = f"{comp.get('name')}.{p.get('name')}"
                    assert values[key] == p[0].get("value"), (name, key)
                    assert p.find("ssv:String", NS) is None, (name, key)
        # OMSimulator's fixed-step master at the SSP's step
        master = sys_el.find("ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/"
                             "oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster",
                             NS)
        assert master is not None and float(master.get("stepSize")) == system.step == 0.01
        # String parameters ride in the FMU copies and read back as parameters (a native
        # plant has the case baked in instead: no ``case`` parameter)
        if native:
            assert "DrillString.case" not in system.parameters
        else:
            assert system.parameters["DrillString.case"] == name_case[name]
        assert system.parameters["Schedule.table"] == name_table[name]
        assert system.parameter_types["Schedule.table"] == "String"
        assert read_ssd(str(path), validate=True).system.name == name[:-4]


def test_write_ssp_skips_a_parameter_the_replacement_lacks(built, tmp_path):
    """docs/bring_your_own_controller.md §4 with a controller that has no ``ti``: written,
    with a warning naming the skipped parameter, as ``drillsim cosim --replace`` does."""
    from drillsim.fmi.ssp import write_ssp

    fmu_dir, ssp_dir = built
    stock = read_ssp(ssp_dir / "rotary_step.ssp")
    fmus = {c: fmu_dir / f"{c}.fmu" for c in stock.components}
    fmus["TopDrivePI"] = fmu_dir / "TorqueRocking.fmu"  # has neither kp, ti nor torque_limit
    with pytest.warns(UserWarning, match=r"TopDrivePI\.kp, TopDrivePI\.ti, "
                                         r"TopDrivePI\.torque_limit"):
        out = write_ssp(tmp_path / "x.ssp", fmus, [], stock.parameters,
                        stop_time=stock.stop_time, step=stock.step)
    written = read_ssp(out).parameters
    assert "TopDrivePI.ti" not in written and written["HoistPI.kp"] == stock.parameters[
        "HoistPI.kp"]


# =========================================================================== no NaN on ports

_FINITE = r"""
import sys
import numpy as np
from fmpy import read_model_description
import zipfile, io, tempfile, os
from drillsim.fmi.cosim import run_system
from drillsim.fmi.ssp import read_ssp
ssp_dir, out, stop = sys.argv[1], sys.argv[2], float(sys.argv[3])
arrays = {}
for name in sys.argv[4:]:
    path = os.path.join(ssp_dir, name)
    system = read_ssp(path)
    record = []
    with zipfile.ZipFile(path) as zf, tempfile.TemporaryDirectory() as tmp:
        for comp, source in system.components.items():
            fmu = os.path.join(tmp, comp + ".fmu")
            with open(fmu, "wb") as fh:
                fh.write(zf.read(source))
            md = read_model_description(fmu, validate=False)
            record += [f"{comp}.{v.name}" for v in md.modelVariables
                       if v.causality == "output"]
    res = run_system(path, stop_time=stop, record=record)
    assert set(record) <= set(res), sorted(set(record) - set(res))
    for key, value in res.items():
        arrays[f"{name}|{key}"] = value
np.savez(out, **arrays)
print("FINITE-DONE", flush=True)
"""


def _run_script(script: str, args: list[str], cwd: Path, marker: str,
                timeout: float = 900) -> subprocess.CompletedProcess[str]:
    """A subprocess that must print ``marker``; pythonfmu's known exit-time abort after it
    is tolerated (docs/fmu_hosts.md)."""
    proc = subprocess.run([sys.executable, "-c", script, *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, "DRILLSIM_FMU_QUIET": "1"})
    done = marker in proc.stdout
    if proc.returncode != 0 and not (done and any(a in proc.stderr for a in EXIT_ABORTS)):
        pytest.fail(f"subprocess failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    assert done, proc.stderr[-3000:]
    return proc


def test_no_fmu_output_is_ever_nan(built, tmp_path):
    """Every standard system, 3 s (the slides' tool-face set point is off then): every Real
    output of every component and every connected input is finite."""
    _, ssp_dir = built
    out = tmp_path / "finite.npz"
    _run_script(_FINITE, [str(ssp_dir), str(out), "3.0", *SYSTEMS], tmp_path, "FINITE-DONE")
    with np.load(out) as z:
        data = {k: z[k] for k in z.files}
    assert {k.partition("|")[0] for k in data} == set(SYSTEMS)
    bad = [k for k, v in data.items() if not np.all(np.isfinite(v))]
    assert not bad, bad
    for name in ("slide_toolface.ssp", "slide_rocking.ssp"):
        active = data[f"{name}|Schedule.tool_face_active"]
        assert np.all(active == 0.0)  # set point off during the first seconds
        np.testing.assert_array_equal(data[f"{name}|ToolFaceController.tool_face_active"],
                                      active)
        assert np.all(data[f"{name}|ToolFaceController.top_drive_speed_setpoint"] == 0.0)
        assert np.all(data[f"{name}|Schedule.tool_face_setpoint"] == 0.0)  # hold: none yet


# =========================================================================== OMSimulator


def python_embedding_env() -> dict[str, str]:
    """What a non-Python master needs to host the pythonfmu FMUs (docs/fmu_hosts.md): this
    interpreter's libpython preloaded (pythonfmu's binary does not link it), PYTHONHOME at
    its base installation (the standard library), PYTHONPATH at the venv's site-packages
    (numpy, scipy, numba, pythonfmu)."""
    libdir = sysconfig.get_config_var("LIBDIR")
    ldlibrary = sysconfig.get_config_var("LDLIBRARY")
    libpython = Path(libdir) / ldlibrary
    if not libpython.is_file() or not ldlibrary.endswith(".so"):
        pytest.skip(f"no shared libpython at {libpython} (a static Python cannot be embedded)")
    return {"LD_PRELOAD": str(libpython), "PYTHONHOME": sys.base_prefix,
            "PYTHONPATH": os.pathsep.join(site.getsitepackages()),
            "DRILLSIM_FMU_QUIET": "1"}


@pytest.fixture(scope="session")
def omsimulator(request) -> Path:
    """The OMSimulator binary, extracted once into pytest's cache folder."""
    if not OMS_TARBALL.is_file():
        pytest.skip(f"OMSimulator 2.1.3 not found ({OMS_TARBALL.relative_to(ROOT.parent)} "
                    "beside the repository)")
    if not sys.platform.startswith("linux"):
        pytest.skip("the prebuilt OMSimulator is linux64")
    cache = Path(request.config.cache.mkdir("omsimulator-2.1.3"))
    binary = cache / "omsimulator-2.1.3" / "bin" / "OMSimulator"
    if not binary.is_file():
        with tarfile.open(OMS_TARBALL) as tar:
            tar.extractall(cache, filter="data")
    assert binary.is_file()
    return binary


_LUA = """
model = oms_importFile("{ssp}")
oms_setResultFile(model, "{csv}")
oms_setLoggingInterval(model, {interval})
oms_instantiate(model)
oms_initialize(model)
status = oms_simulate(model)
io.stderr:write("OMS-SIMULATED " .. tostring(status) .. "\\n")
oms_terminate(model)
io.stderr:write("OMS-TERMINATED\\n")
oms_delete(model)
"""


def run_omsimulator(binary: Path, ssp: Path, work: Path, interval: float = 0.1
                    ) -> tuple[dict[str, np.ndarray], str]:
    """Run ``ssp`` unchanged in OMSimulator through its Lua API, which takes the SSP's
    default experiment (its command line stops at 1 s unless given --stopTime); returns the
    result (``"time"`` and ``"Comp.var"``, the last row of each time) and the log.

    A crash after the model terminated (pythonfmu 0.7.0's interpreter teardown in a C++
    host, docs/fmu_hosts.md) is reported as a warning when the result is complete; a crash
    before is a failure."""
    csv_path = work / f"{ssp.stem}_oms.csv"
    script = work / f"{ssp.stem}.lua"
    script.write_text(_LUA.format(ssp=ssp, csv=csv_path, interval=interval), encoding="utf-8")
    proc = subprocess.run([str(binary), str(script)], cwd=work, capture_output=True, text=True,
                          timeout=3600, env={**os.environ, **python_embedding_env()})
    log = proc.stdout + proc.stderr
    assert "OMS-SIMULATED 0" in log, (proc.returncode, log[-3000:])  # oms_status_ok
    with csv_path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    system = read_ssp(ssp)
    prefix = f"{system.name}.{system.name}."
    header = [h.strip().removeprefix(prefix) for h in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:] if r])
    last = np.r_[np.diff(data[:, 0]) > 0, True]  # OMSimulator writes some times twice
    result = {h: data[last, i] for i, h in enumerate(header)}
    assert result["time"][-1] == pytest.approx(system.stop_time), log[-3000:]
    if proc.returncode != 0:
        if "OMS-TERMINATED" not in log:
            pytest.fail(f"OMSimulator failed ({proc.returncode}):\n{log[-3000:]}")
        warnings.warn(f"OMSimulator exited with {proc.returncode} after {ssp.name} had "
                      "terminated (pythonfmu teardown), result complete", stacklevel=2)
    return result, log


_DRILLSIM = r"""
import sys
import numpy as np
from drillsim.fmi.cosim import run_system
ssp, out = sys.argv[1], sys.argv[2]
rec = ["DrillString.tool_face", "DrillString.wob"]
res = {f"{m}|{k}": v for m in ("gauss-seidel", "jacobi")
       for k, v in run_system(ssp, method=m, record=rec).items()}
np.savez(out, **res)
print("DRILLSIM-DONE", flush=True)
"""


@pytest.fixture(scope="module")
def oms_and_drillsim(built, omsimulator, tmp_path_factory) -> dict[str, dict]:
    """slide_toolface.ssp and rotary_step.ssp in OMSimulator and in drillsim cosim."""
    _, ssp_dir = built
    work = tmp_path_factory.mktemp("oms")
    out: dict[str, dict] = {}
    for name in ("slide_toolface.ssp", "rotary_step.ssp"):
        oms, log = run_omsimulator(omsimulator, ssp_dir / name, work)
        npz = work / f"{name}.npz"
        _run_script(_DRILLSIM, [str(ssp_dir / name), str(npz)], work, "DRILLSIM-DONE")
        with np.load(npz) as z:
            ours: dict[str, dict[str, np.ndarray]] = {}
            for key in z.files:
                method, _, var = key.partition("|")
                ours.setdefault(method, {})[var] = z[key]
        out[name] = {"oms": oms, "log": log, **ours}
    return out


@pytest.mark.slow
def test_omsimulator_runs_the_stock_systems_without_algebraic_loops(oms_and_drillsim):
    for name, res in oms_and_drillsim.items():
        log = res["log"]
        assert "Alg. loop" not in log, (name, log[-2000:])
        assert not [line for line in log.splitlines()
                    if line.startswith(("error:", "warning:"))], (name, log[-2000:])
        bad = [k for k, v in res["oms"].items() if not np.all(np.isfinite(v))]
        assert not bad, (name, bad)


@pytest.mark.slow
def test_omsimulator_ends_where_drillsim_cosim_ends(oms_and_drillsim):
    """OMSimulator's fixed-step master is a Jacobi master: over the first 30 s of the slide
    it gives ``drillsim cosim --method jacobi``'s plant outputs to 1e-8 of their range (its
    CSV has 12 digits; measured with the native plant: 2e-10). Over the whole 900 s of
    sliding on stick/slip friction such differences grow (measured: 0.001 deg of tool face
    at the end), hence the end tool face within 0.01 deg and WOB within 1e-4. Gauss–Seidel
    (one step less delay per loop) ends within 0.5 deg and 0.05 rpm. Printed for the record:
    tool face at the end of the slide, WOB, the rotary step's top-drive speed."""
    from drillsim.units import LBF, RPM

    slide = oms_and_drillsim["slide_toolface.ssp"]
    oms = slide["oms"]
    jacobi = slide["jacobi"]
    h = jacobi["time"][1] - jacobi["time"][0]
    early = oms["time"] <= 30.0
    index = np.rint(oms["time"][early] / h).astype(int)
    np.testing.assert_allclose(jacobi["time"][index], oms["time"][early], atol=1e-9)
    for key in ("DrillString.tool_face", "DrillString.wob", "DrillString.block_velocity",
                "DrillString.top_drive_speed", "DrillString.top_drive_angle"):
        scale = max(float(np.ptp(jacobi[key])), 1e-12)
        diff = np.max(np.abs(oms[key][early] - jacobi[key][index]))
        assert diff <= 1e-8 * scale, (key, diff, scale)
    tf_oms, wob_oms = oms["DrillString.tool_face"][-1], oms["DrillString.wob"][-1]
    rotary = oms_and_drillsim["rotary_step.ssp"]
    rpm_oms = rotary["oms"]["DrillString.top_drive_speed"][-1] / RPM
    for method in ("jacobi", "gauss-seidel"):
        ours = slide[method]
        tf_ours, wob_ours = ours["DrillString.tool_face"][-1], ours["DrillString.wob"][-1]
        rpm_ours = rotary[method]["DrillString.top_drive_speed"][-1] / RPM
        print(f"\nOMSimulator vs drillsim cosim --method {method}: slide_toolface at "
              f"{oms['time'][-1]:g} s: tool face {tf_oms:.6f} / {tf_ours:.6f} deg, WOB "
              f"{wob_oms / LBF:.4f} / {wob_ours / LBF:.4f} lbf; rotary_step at "
              f"{rotary['oms']['time'][-1]:g} s: top drive {rpm_oms:.6f} / {rpm_ours:.6f} rpm")
        tf_diff = abs((tf_oms - tf_ours + 180.0) % 360.0 - 180.0)
        if method == "jacobi":
            assert tf_diff < 0.01
            assert wob_oms == pytest.approx(wob_ours, rel=1e-4)
            assert rpm_oms == pytest.approx(rpm_ours, rel=1e-6)
        else:
            assert tf_diff < 0.5
            assert wob_oms == pytest.approx(wob_ours, rel=1e-3)
            assert rpm_oms == pytest.approx(rpm_ours, abs=0.05)
    assert abs(tf_oms - 90.0) < 5.0  # held at the set point within the deadband
    assert rpm_oms == pytest.approx(60.0, abs=1.5)
