"""Bring your own controller (docs/bring_your_own_controller.md): the from-scratch top-drive
speed controller in examples/byoc/ replaces TopDrivePI in rotary_step.ssp.

The FMUs are built in subprocesses (pythonfmu's build imports the slave module) and every
run that instantiates pythonfmu FMUs happens in a subprocess too (module cache and the
process-exit abort noted in docs/fmu_hosts.md and drillsim.fmi.cosim). The negative cases fail
in the master's checks, before any FMU is instantiated, so they run here.
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from drillsim.errors import DrillsimError
from drillsim.fmi.cosim import run_system
from drillsim.fmi.ssp import read_ssp

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "byoc" / "my_speed_controller.py"
DOC = ROOT / "docs" / "bring_your_own_controller.md"
RPM = 2.0 * math.pi / 60.0
SETPOINT_RPM = 60.0  # rotary_step: the schedule steps the top drive 0 -> 60 rpm at 10 s
STEP_TIME = 10.0
EXIT_ABORT = "corrupted double-linked list"  # pythonfmu's exit-time abort (docs/fmu_hosts.md)


def _pythonfmu_build(script: Path, dest: Path) -> Path:
    """``pythonfmu build -f SCRIPT -d DEST`` in a subprocess; the built FMU's path."""
    proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script),
                           "-d", str(dest)], cwd=dest, capture_output=True, text=True,
                          timeout=120)
    built = sorted(dest.glob("*.fmu"), key=lambda p: p.stat().st_mtime)
    if proc.returncode != 0 or not built:
        pytest.fail(f"pythonfmu build of {script.name} failed:\n{proc.stdout[-2000:]}"
                    f"\n{proc.stderr[-2000:]}")
    return built[-1]


def _with_unit(fmu: Path, out: Path, variable: str, unit: str) -> Path:
    """A copy of ``fmu`` whose ``variable`` declares ``unit`` (added to UnitDefinitions)."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                ET.SubElement(root.find("UnitDefinitions"), "Unit", {"name": unit})
                for sv in root.iter("ScalarVariable"):
                    if sv.get("name") == variable:
                        real = sv.find("Real")
                        real.set("unit", unit)
                        real.attrib.pop("displayUnit", None)
                data = ET.tostring(root, encoding="utf-8", xml_declaration=True)
            dst.writestr(item, data)
    return out


@pytest.fixture(scope="module")
def acme(tmp_path_factory) -> dict[str, Path]:
    """The example controller as the doc builds it, a copy with a misspelled input port
    (its own module and class name) and a copy that declares the speed in rpm."""
    good = _pythonfmu_build(EXAMPLE, tmp_path_factory.mktemp("byoc"))
    typo_dir = tmp_path_factory.mktemp("byoc_typo")
    source = EXAMPLE.read_text(encoding="utf-8")
    source = source.replace("AcmeTopDriveSpeed", "AcmeTopDriveSpeedTypo")
    source = source.replace("top_drive_speed_setpoint", "top_drive_speed_set_point")
    script = typo_dir / "acme_typo_controller.py"
    script.write_text(source, encoding="utf-8")
    typo = _pythonfmu_build(script, typo_dir)
    rpm = _with_unit(good, typo_dir / "AcmeRpm.fmu", "top_drive_speed", "rpm")
    # a controller without a ``ti`` parameter (its integral time has another name)
    noti_dir = tmp_path_factory.mktemp("byoc_noti")
    source = EXAMPLE.read_text(encoding="utf-8").replace("AcmeTopDriveSpeed", "AcmeNoTi")
    script = noti_dir / "acme_noti_controller.py"
    script.write_text(re.sub(r"\bti\b", "integral_time", source), encoding="utf-8")
    noti = _pythonfmu_build(script, noti_dir)
    return {"good": good, "typo": typo, "rpm": rpm, "noti": noti}


@pytest.fixture(scope="module")
def rotary_step(standard_fmus_linux64) -> Path:
    """The project's FMUs (build_fmu.py in a subprocess, linux64; every platform:
    test_cosim) and rotary_step.ssp, the run's shared build (tests/conftest.py; read-only)."""
    _, ssp_dir, names = standard_fmus_linux64
    assert "rotary_step.ssp" in names
    return ssp_dir / "rotary_step.ssp"


_RUN = r"""
import sys, warnings
import numpy as np
from drillsim.fmi.cosim import run_system
ssp, fmu, out = sys.argv[1:4]
keep = ("time", "DrillString.top_drive_speed", "TopDrivePI.top_drive_torque")
runs = {}
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    runs["stock"] = run_system(ssp)
    runs["acme"] = run_system(ssp, replace={"TopDrivePI": fmu})
    runs["acme_b1"] = run_system(ssp, replace={"TopDrivePI": fmu},
                                 overrides={"TopDrivePI.setpoint_weight": 1.0})
arrays = {f"{run}|{k}": v for run, res in runs.items() for k, v in res.items() if k in keep}
np.savez(out, warnings=np.array([str(w.message) for w in caught] or [""]), **arrays)
print("BYOC-RUNS-DONE", flush=True)
"""


@pytest.fixture(scope="module")
def runs(acme, rotary_step, tmp_path_factory) -> dict[str, dict[str, np.ndarray]]:
    """rotary_step.ssp with the stock TopDrivePI, with the example controller in its place,
    and with the example at set-point weight 1 (one subprocess)."""
    work = tmp_path_factory.mktemp("byoc_run")
    out = work / "runs.npz"
    proc = subprocess.run([sys.executable, "-c", _RUN, str(rotary_step), str(acme["good"]),
                           str(out)], cwd=work, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "DRILLSIM_FMU_QUIET": "1"})
    finished = "BYOC-RUNS-DONE" in proc.stdout and out.is_file()
    if proc.returncode != 0:
        # judge by the output when the known exit-time abort hits after the work was done
        if not (finished and EXIT_ABORT in proc.stderr):
            pytest.fail(f"co-simulation subprocess failed ({proc.returncode}):\n"
                        f"{proc.stderr[-3000:]}")
        warnings.warn(f"co-simulation subprocess aborted at exit ({EXIT_ABORT!r}) after "
                      "writing its results", stacklevel=1)
    assert finished, proc.stderr[-3000:]
    data: dict[str, dict[str, np.ndarray]] = {}
    with np.load(out) as z:
        assert not any(w for w in z["warnings"]), list(z["warnings"])  # every SSP gain used
        for key in z.files:
            run, _, var = key.partition("|")
            if var:
                data.setdefault(run, {})[var] = z[key]
    return data


# =========================================================================== closed loop


def test_replacement_holds_60_rpm(runs):
    res = runs["acme"]
    t = res["time"]
    rpm = res["DrillString.top_drive_speed"] / RPM
    assert t[-1] == pytest.approx(40.0)
    assert np.all(np.isfinite(rpm)) and np.all(np.isfinite(res["TopDrivePI.top_drive_torque"]))
    assert np.all(np.abs(rpm[t < STEP_TIME - 1e-9]) < 1e-6)  # at rest before the step
    last = t >= t[-1] - 5.0 - 1e-9
    assert np.mean(rpm[last]) == pytest.approx(SETPOINT_RPM, rel=0.02)
    assert np.max(np.abs(rpm[last] - SETPOINT_RPM)) < 0.05 * SETPOINT_RPM


def test_replacement_really_ran(runs, rotary_step):
    """The set-point step kicks the torque by b·kp·Δr (b = setpoint_weight, kp = the SSP's
    TopDrivePI.kp, which the replacement received; its integral starts a step later), not
    by the stock PI's kp·Δr·(1 + h/ti); a smaller kick means less overshoot, and
    --set TopDrivePI.setpoint_weight=1 gives the full proportional kick."""
    system = read_ssp(rotary_step)
    kp, ti = system.parameters["TopDrivePI.kp"], system.parameters["TopDrivePI.ti"]
    step = SETPOINT_RPM * RPM

    def kick(res: dict[str, np.ndarray]) -> float:
        torque = res["TopDrivePI.top_drive_torque"]
        return float(torque[np.argmax(np.abs(torque) > 0.0)])

    assert kick(runs["stock"]) == pytest.approx(kp * step * (1 + system.step / ti), rel=1e-9)
    assert kick(runs["acme"]) == pytest.approx(0.5 * kp * step, rel=1e-9)
    assert kick(runs["acme_b1"]) == pytest.approx(kp * step, rel=1e-9)
    speed = {k: r["DrillString.top_drive_speed"] / RPM for k, r in runs.items()}
    np.testing.assert_array_equal(runs["acme"]["time"], runs["stock"]["time"])
    assert np.max(np.abs(speed["acme"] - speed["stock"])) > 5.0  # rpm: a different law
    assert np.max(speed["acme"]) < np.max(speed["stock"]) - 2.0  # less overshoot
    assert np.max(np.abs(speed["acme_b1"] - speed["acme"])) > 5.0  # the parameter acts


# =========================================================================== master checks


def test_misspelled_port_is_a_clear_error(acme, rotary_step, tmp_path, capsys):
    with pytest.raises(DrillsimError) as info:
        run_system(rotary_step, replace={"TopDrivePI": acme["typo"]})
    msg = str(info.value)
    assert "replacement for component 'TopDrivePI' lacks the port(s) " \
           "top_drive_speed_setpoint (input)" in msg
    assert "top_drive_speed_set_point (input)" in msg  # what it has instead
    from drillsim.cli.main import main

    assert main(["cosim", str(rotary_step), "--replace", f"TopDrivePI={acme['typo']}",
                 "-o", str(tmp_path / "x.csv"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drillsim: error: ") and err.count("\n") == 1, err
    assert "lacks the port(s) top_drive_speed_setpoint (input)" in err
    assert not (tmp_path / "x.csv").exists()


def test_units_are_declared_and_checked(acme, rotary_step):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(acme["good"])) == []
    md = read_model_description(str(acme["good"]))
    ports = {v.name: (v.causality, v.unit) for v in md.modelVariables}
    assert ports["top_drive_speed_setpoint"] == ("input", "rad/s")
    assert ports["top_drive_speed"] == ("input", "rad/s")
    assert ports["top_drive_torque"] == ("output", "N.m")
    assert md.coSimulation.modelIdentifier == "AcmeTopDriveSpeed"
    with zipfile.ZipFile(acme["good"]) as zf:  # the torque is held: no direct feedthrough
        root = ET.fromstring(zf.read("modelDescription.xml"))
    assert [u.get("dependencies") for u in root.iterfind("ModelStructure/Outputs/Unknown")] \
        == [""]
    with pytest.raises(DrillsimError, match=r"unit mismatch: DrillString.top_drive_speed is "
                                            r"\[rad/s\], TopDrivePI.top_drive_speed is \[rpm\]"):
        run_system(rotary_step, replace={"TopDrivePI": acme["rpm"]})


# =========================================================================== the law alone


def _slave(**parameters: float):
    """The example's slave class used as a plain Python object (no FMU, no master)."""
    spec = importlib.util.spec_from_file_location("byoc_example_under_test", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    slave = module.AcmeTopDriveSpeed(instance_name="test", resources=None)
    for name, value in parameters.items():
        setattr(slave, name, value)
    return slave


def test_law_limits_torque_and_does_not_wind_up():
    h = 0.01
    s = _slave(kp=1000.0, ti=1.0, torque_limit=100.0)
    s.exit_initialization_mode()
    assert s.top_drive_torque == 0.0
    s.top_drive_speed_setpoint = 10.0  # far more than the limit can follow
    for k in range(2000):
        assert s.do_step(k * h, h)
        assert abs(s.top_drive_torque) <= 100.0
    assert s.top_drive_torque == 100.0
    # back-calculation keeps the integral near its equilibrium (5100 N.m here) instead of
    # growing by kp/ti·e = 10 kN.m every second
    assert s._integral < 6000.0
    s.top_drive_speed = 10.0  # speed reached: the torque leaves the limit at once
    assert s.do_step(20.0, h) and s.top_drive_torque < 100.0


def test_law_derivative_and_bad_inputs():
    h = 0.01
    s = _slave(kp=1000.0, ti=1.0, td=0.1, derivative_filter=10.0, setpoint_weight=0.0)
    s.exit_initialization_mode()
    s.top_drive_speed = 0.1  # the measurement jumps: the derivative pushes back
    assert s.do_step(0.0, h) and s._derivative == pytest.approx(-1000.0 * 0.1 * 0.1 / 0.02)
    s.top_drive_speed = math.nan
    assert s.do_step(h, h) is False
    assert "input not finite" in s.log_queue[-1].msg
    bad = _slave(ti=0.0)
    bad.exit_initialization_mode()
    assert "parameter ti = 0.0 must be finite and > 0" in bad.log_queue[-1].msg
    assert bad.do_step(0.0, h) is False


def test_doc_lists_the_example_verbatim():
    doc = DOC.read_text(encoding="utf-8")
    listing = "```python\n" + EXAMPLE.read_text(encoding="utf-8").rstrip("\n") + "\n```"
    assert listing in doc, "docs/bring_your_own_controller.md: the listing differs from the file"


# =========================================================================== §4 of the doc

_SECTION_4_RUN = r"""
import sys, warnings
from drillsim.cli.main import main
warnings.simplefilter("always")
exec(compile(open(sys.argv[1]).read(), "doc section 4", "exec"))
code = main(["cosim", "build/byoc/rotary_step_acme.ssp", "--stop-time", "12", "-o",
             "acme.csv", "--quiet"])
print("SECTION-4-DONE", code, flush=True)
"""


def _section_4_script() -> str:
    """The first Python listing of §4 of the doc, verbatim."""
    doc = DOC.read_text(encoding="utf-8")
    section = doc[doc.index("## 4. "):doc.index("## 5. ")]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


@pytest.mark.parametrize("variant", ["good", "noti"])
def test_doc_section_4_writes_and_runs_the_system(variant, acme, rotary_step, tmp_path):
    """§4's script as printed (it expects build/systems/rotary_step.ssp and
    build/byoc/AcmeTopDriveSpeed.fmu), with the example and with a controller that has no
    ``ti``: the latter's ``TopDrivePI.ti`` is left out with a warning; both files run."""
    (tmp_path / "build" / "systems").mkdir(parents=True)
    (tmp_path / "build" / "byoc").mkdir()
    shutil.copy(rotary_step, tmp_path / "build" / "systems" / "rotary_step.ssp")
    shutil.copy(acme[variant], tmp_path / "build" / "byoc" / "AcmeTopDriveSpeed.fmu")
    script = tmp_path / "section4.py"
    script.write_text(_section_4_script(), encoding="utf-8")
    proc = subprocess.run([sys.executable, "-c", _SECTION_4_RUN, str(script)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "DRILLSIM_FMU_QUIET": "1"})
    done = "SECTION-4-DONE 0" in proc.stdout
    if proc.returncode != 0 and not (done and EXIT_ABORT in proc.stderr):
        pytest.fail(f"section 4 failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n"
                    f"{proc.stderr[-3000:]}")
    assert done, proc.stderr[-3000:]
    written = read_ssp(tmp_path / "build" / "byoc" / "rotary_step_acme.ssp")
    stock = read_ssp(rotary_step)
    warned = "lack the parameter(s) TopDrivePI.ti;" in proc.stderr
    if variant == "good":
        assert written.parameters == stock.parameters and not warned, proc.stderr[-2000:]
    else:
        assert warned, proc.stderr[-2000:]
        assert written.parameters == {k: v for k, v in stock.parameters.items()
                                      if k != "TopDrivePI.ti"}
    lines = (tmp_path / "acme.csv").read_text().splitlines()
    assert len(lines) == 1 + 1201  # 12 s at 0.01 s, and the start
