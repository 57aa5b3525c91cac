"""Native plant FMUs (``drillsim export-fmu``, ``fmu_src/native``) driven by real masters.

fmpy, libcosim, OMSimulator 2.1.3 and a small C host (``tests/native_host/host.c``, started
with an empty environment) run the exported ``DrillString.fmu``; each must give the Python
simulator's outputs (``drillsim.physics.simulator.Simulation``, the same engine behind ctypes) to
1e-9 relative. Also: the modelDescription against the pythonfmu plant's tables, the shared
library's symbols, FMU states (corrupt/truncated blobs are fmi2Error and the instance goes
on), FMI state-machine errors, tunable parameters, 200 processes in a row, and the closed
loop with the C top-drive PI controller (examples/c_controller) with no Python in the
process (C host, OMSimulator).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

import drillsim_fmu_common as common  # noqa: E402

from drillsim.case import load_case  # noqa: E402
from drillsim.fmi import native_fmu  # noqa: E402
from drillsim.physics.simulator import Simulation  # noqa: E402
from drillsim.physics.telemetry import MwdTelemetry  # noqa: E402

CASE = "appalachia"  # mud motor, on bottom: bit, motor and contact all take part
LOOP_CASE = "string1_step"  # rotary_step's case: string #1 off bottom
H = 0.01  # communication step [s]
RTOL = 1e-9
OUTPUTS = [name for name, _, _ in common.PLANT_OUTPUTS]
#: OMSimulator 2.1.3 (linux64 tarball): $DRILLSIM_OMSIMULATOR, else the team's tools folder
#: beside the checkout; the OMSimulator tests skip without it
OMS_TARBALL = Path(os.environ.get("DRILLSIM_OMSIMULATOR", ROOT.parent / "shared" / "tools"
                                  / "omsimulator-2.1.3-linux64.tar.xz"))
PI_GUID = "{c0de0000-70d0-4e1f-9a01-70bd21e00001}"


def close(a: np.ndarray, b: np.ndarray, rtol: float = RTOL) -> float:
    """Largest |a - b| relative to max(|b|, scale of the column), for the messages."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), rtol * scale)))


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def plant(tmp_path_factory) -> Path:
    """DrillString.fmu of CASE, linux64 only (what runs here)."""
    out = tmp_path_factory.mktemp("native") / "DrillString.fmu"
    return native_fmu.export_fmu(CASE, out, platforms=["linux64"])


@pytest.fixture(scope="module")
def loop_plant(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native_loop") / "DrillString.fmu"
    return native_fmu.export_fmu(LOOP_CASE, out, platforms=["linux64"])


def extract(fmu: Path, where: Path) -> Path:
    folder = where / fmu.stem
    if not folder.is_dir():
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(folder)
        for lib in folder.glob("binaries/*/*"):
            lib.chmod(0o755)
    return folder


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    """tests/native_host/host.c, compiled now (gcc, ASan + UBSan)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the C host cannot be compiled")
    exe = tmp_path_factory.mktemp("host") / "host"
    cmd = [gcc, "-std=c11", "-O1", "-g", "-Wall", "-Wextra", "-Werror",
           "-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
           f"-I{ROOT / 'fmu_src' / 'native'}", str(ROOT / "tests" / "native_host" / "host.c"),
           "-o", str(exe), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


@pytest.fixture(scope="module")
def pi_fmu(tmp_path_factory) -> Path:
    """examples/c_controller: TopDrivePI_C.fmu (linux64)."""
    out = tmp_path_factory.mktemp("pi") / "TopDrivePI_C.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "c_controller" / "build.py"),
                           "-o", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def omsimulator(tmp_path_factory) -> Path:
    """OMSimulator 2.1.3 unpacked from ``OMS_TARBALL`` (skipped when it is not there)."""
    if not OMS_TARBALL.is_file():
        pytest.skip(f"OMSimulator tarball not found at {OMS_TARBALL} (set "
                    "DRILLSIM_OMSIMULATOR)")
    where = tmp_path_factory.mktemp("oms")
    with tarfile.open(OMS_TARBALL) as tf:
        tf.extractall(where, filter="tar")
    exe = where / "omsimulator-2.1.3" / "bin" / "OMSimulator"
    assert exe.is_file()
    return exe


def env_empty() -> dict[str, str]:
    return {"PATH": "/usr/bin:/bin"}


# --------------------------------------------------------------------------- references

#: input schedule (t_from [s], hook load fraction of static, torque [N.m], flow [m3/s])
SCHEDULE = ((0.0, 0.97, 0.0, 0.0), (0.5, 0.97, 9000.0, 0.0), (1.5, 0.9, 9000.0, 0.03))
T_END = 2.5


def inputs_at(t: float, static: float) -> tuple[float, float, float]:
    row = [r for r in SCHEDULE if r[0] <= t + 1e-9][-1]
    return row[1] * static, row[2], row[3]


def python_run(case: str, n: int, static: float | None = None) -> dict[str, np.ndarray]:
    """Simulation + MwdTelemetry with the schedule held over each step of H (row 0: start)."""
    c = load_case(case)
    sim = Simulation(c)
    s = sim.static_hook_load_n if static is None else static
    mwd = MwdTelemetry(c.value("mwd", "update_period_s"), c.value("mwd", "latency_s"),
                       initial_deg=sim.tool_face_deg())
    rows = []
    out = sim.outputs()
    rows.append({**out, "tool_face_mwd": mwd.step(0.0, out["tool_face"])})
    for k in range(n):
        out = sim.step(*inputs_at(k * H, s), H)
        rows.append({**out, "tool_face_mwd": mwd.step((k + 1) * H, out["tool_face"])})
    res = {name: np.array([float(r[name]) for r in rows]) for name in OUTPUTS
           if name != "static_hook_load"}
    res["static_hook_load"] = np.full(n + 1, sim.static_hook_load_n)
    res["on_bottom"] = np.array([float(r["on_bottom"]) for r in rows])
    return res


# --------------------------------------------------------------------------- description


def test_model_description_has_the_pythonfmu_plants_ports_units_and_structure(plant):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(plant)) == []
    md = read_model_description(str(plant))
    assert md.coSimulation.modelIdentifier == "DrillString"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert not md.coSimulation.needsExecutionTool
    vs = {v.name: v for v in md.modelVariables}
    for name, unit, desc in common.PLANT_INPUTS:
        assert (vs[name].causality, vs[name].unit, vs[name].description) == ("input", unit, desc)
    for name, unit, desc in common.PLANT_OUTPUTS:
        v = vs[name]
        assert (v.causality, v.unit, v.description) == ("output", unit, desc), name
        assert v.displayUnit == common.DEFAULT_DISPLAY_UNIT.get(unit)
    assert vs["on_bottom"].type == "Boolean" and vs["on_bottom"].causality == "output"
    assert "case" not in vs  # the case is baked at export
    tunable = ["internal_step", "mwd_update_period", "mwd_latency", "tool_face_offset",
               "friction_cased", "friction_open_hole"]
    assert [n for n, v in vs.items() if v.causality == "parameter"] == tunable
    assert all(vs[n].variability == "tunable" for n in tunable)
    case = load_case(CASE)
    assert float(vs["internal_step"].start) == case.value("solver", "dt_s")
    assert float(vs["mwd_update_period"].start) == case.value("mwd", "update_period_s")
    baked = native_fmu.bake(CASE)
    assert float(vs["pump_flow"].max) == baked.scalars["max_pump_flow_m3_s"] > 0
    assert float(vs["pump_flow"].min) == 0.0
    # outputs depend on the state only: no algebraic loops through the plant
    assert len(md.outputs) == len(OUTPUTS) + 1
    assert all(u.dependencies == [] for u in md.outputs)
    with zipfile.ZipFile(plant) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
        names = set(zf.namelist())
    xml_outputs = root.findall("ModelStructure/Outputs/Unknown")
    assert all(u.get("dependencies") == "" for u in xml_outputs)
    assert len(root.findall("ModelStructure/InitialUnknowns/Unknown")) == len(xml_outputs)
    assert {"resources/model.dsmodel", "binaries/linux64/DrillString.so",
            "sources/buildDescription.xml", "sources/fmi2_plant.c",
            "sources/drillsim_engine.h"} <= names
    assert not any(n.endswith(".py") for n in names)


def test_shared_library_needs_only_libc_and_exports_only_fmi2(plant, tmp_path):
    if shutil.which("nm") is None:
        pytest.skip("nm is not installed")
    lib = extract(plant, tmp_path) / "binaries" / "linux64" / "DrillString.so"
    undefined = native_fmu.undefined_symbols(lib)
    assert undefined and all("@GLIBC_" in s for s in undefined), undefined
    assert not [s for s in undefined if "Py" in s]
    exported = native_fmu.exported_symbols(lib)
    assert exported and all(s.startswith("fmi2") for s in exported), exported
    needed = subprocess.run(["objdump", "-p", str(lib)], capture_output=True, text=True).stdout
    libs = {line.split()[-1] for line in needed.splitlines() if "NEEDED" in line}
    assert libs <= {"libc.so.6", "libm.so.6"}, libs


def macho_exports(data: bytes) -> list[str]:
    """Exported symbol names of a 64-bit Mach-O library, from its export trie
    (LC_DYLD_INFO_ONLY or LC_DYLD_EXPORTS_TRIE)."""
    ncmds = struct.unpack_from("<I", data, 16)[0]
    pos, trie = 32, None
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, pos)
        if cmd == 0x80000022:  # LC_DYLD_INFO_ONLY: export_off, export_size at +40
            off, n = struct.unpack_from("<II", data, pos + 40)
            trie = data[off:off + n]
        elif cmd == 0x80000033:  # LC_DYLD_EXPORTS_TRIE: dataoff, datasize
            off, n = struct.unpack_from("<II", data, pos + 8)
            trie = data[off:off + n]
        pos += size
    assert trie is not None, "no export trie"

    def uleb(i: int) -> tuple[int, int]:
        value = shift = 0
        while True:
            b = trie[i]
            i += 1
            value |= (b & 0x7F) << shift
            shift += 7
            if b < 0x80:
                return value, i

    names: list[str] = []

    def walk(node: int, prefix: bytes) -> None:
        terminal, i = uleb(node)
        if terminal:
            names.append(prefix.decode())
        i += terminal
        count = trie[i]
        i += 1
        for _ in range(count):
            end = trie.index(b"\0", i)
            edge = trie[i:end]
            child, i = uleb(end + 1)
            walk(child, prefix + edge)

    walk(0, b"")
    return names


def test_cross_compiled_binaries_for_windows_and_macos(tmp_path):
    out = native_fmu.export_fmu(LOOP_CASE, tmp_path / "All.fmu")
    with zipfile.ZipFile(out) as zf:
        dll = zf.read("binaries/win64/DrillString.dll")
        dylib = zf.read("binaries/darwin64/DrillString.dylib")
        assert "binaries/linux64/DrillString.so" in zf.namelist()
    assert dll[:2] == b"MZ"
    assert struct.unpack("<I", dylib[:4])[0] == 0xFEEDFACF  # 64-bit Mach-O
    linker = {"__mh_dylib_header", "___dso_handle"}  # the linker's own, in every dylib
    exports = [n for n in macho_exports(dylib) if n not in linker]
    assert exports and all(n.startswith("_fmi2") for n in exports), exports
    assert "_fmi2DoStep" in exports
    objdump = shutil.which("objdump")
    if objdump:
        (tmp_path / "x.dll").write_bytes(dll)
        text = subprocess.run([objdump, "-p", str(tmp_path / "x.dll")], capture_output=True,
                              text=True).stdout
        table = text.split("[Ordinal/Name Pointer] Table", 1)
        if len(table) == 2:
            names = []
            for ln in table[1].splitlines()[1:]:  # "\t[   0] fmi2CancelStep" rows
                m = re.match(r"\s*\[\s*\d+\]\s+(\S+)\s*$", ln)
                if m is None:
                    break
                names.append(m.group(1))
            assert names and all(n.startswith("fmi2") for n in names), names


# --------------------------------------------------------------------------- fmpy


def _fmpy_input(static: float) -> np.ndarray:
    """The schedule as fmpy input rows: a repeated time makes a step (no interpolation)."""
    rows = []
    for i, (t, *_) in enumerate(SCHEDULE):
        if i > 0:
            rows.append((t, *inputs_at(SCHEDULE[i - 1][0], static)))
        rows.append((t, *inputs_at(t, static)))
    rows.append((T_END, *inputs_at(T_END, static)))
    return np.array(rows, dtype=[("time", float), ("hook_load", float),
                                 ("top_drive_torque", float), ("pump_flow", float)])


def test_fmpy_gives_the_python_simulators_outputs(plant):
    from fmpy import simulate_fmu

    n = round(T_END / H)
    ref = python_run(CASE, n)
    static = float(ref["static_hook_load"][0])
    res = simulate_fmu(str(plant), start_time=0.0, stop_time=T_END, step_size=H,
                       output_interval=H, input=_fmpy_input(static),
                       output=[*OUTPUTS, "on_bottom"])
    assert len(res) == n + 1
    for name in OUTPUTS:
        assert close(res[name], ref[name]) <= RTOL, name
    assert np.array_equal(res["on_bottom"].astype(float), ref["on_bottom"])
    # the run did something: rotation, flow through the motor
    assert ref["top_drive_speed"][-1] > 0.5 and ref["motor_speed"][-1] > 1.0


def _slave(fmu: Path, tmp_path: Path):
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    folder = extract(fmu, tmp_path)
    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return slave, vr


_LOG_AFTER_COSIM = r"""
import gc, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from drillsim.fmi.cosim import _callbacks
for _ in range(3):  # what every drillsim.fmi.cosim run does, its logger then garbage
    cb = _callbacks(lambda *args: None)
del cb
gc.collect()
junk = [bytearray(64) for _ in range(100000)]  # reuse the freed memory
fmu, where = sys.argv[1], sys.argv[2]
md = read_model_description(fmu)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, where),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
s.instantiate()  # fmpy's default callbacks, through its logger proxy
try:
    s.doStep(0.0, 0.01)  # not initialized: fmi2Error with a logged message
except Exception as exc:
    print("refused:", type(exc).__name__)
"""


def test_a_log_message_after_drillsim_cosim_in_the_same_process(plant, tmp_path):
    """fmpy's logger proxy keeps ONE process-wide logger; drillsim.fmi.cosim's loggers must stay
    alive, or an FMU logging through fmpy's default callbacks later segfaults (seen in the
    full test run)."""
    proc = subprocess.run([sys.executable, "-c", _LOG_AFTER_COSIM, str(plant),
                           str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr)
    assert "refused: FMICallException" in proc.stdout


def test_corrupt_or_truncated_state_is_fmi2error_and_the_instance_goes_on(plant, tmp_path):
    from fmpy.fmi1 import FMICallException

    slave, vr = _slave(plant, tmp_path)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    static = slave.getReal([vr["static_hook_load"]])[0]
    slave.setReal([vr["hook_load"], vr["top_drive_torque"]], [0.98 * static, 8000.0])
    slave.doStep(0.0, 0.1)
    state = slave.getFMUstate()
    blob = bytes(slave.serializeFMUstate(state))
    w = vr["top_drive_speed"]

    def refused(data: bytes) -> None:
        with pytest.raises(FMICallException) as info:
            slave.deSerializeFMUstate(data)
        assert info.value.status == 3  # fmi2Error

    def with_checksum(data: bytearray) -> bytes:  # past the outer checksum to the checks inside
        data[-8:] = struct.pack("<Q", native_fmu_fnv(bytes(data[:-8])))
        return bytes(data)

    refused(b"")
    for cut in (1, 9, len(blob) // 3, len(blob) - 1):
        refused(blob[:cut])
    for i in range(0, len(blob), max(1, len(blob) // 17)):
        bad = bytearray(blob)
        bad[i] ^= 0xA5
        refused(bytes(bad))
    # a valid outer checksum around a broken engine blob or a NaN time
    bad = bytearray(blob)
    bad[len(blob) // 2] ^= 0x01
    refused(with_checksum(bad))
    head = 8 + 16 + 8 + 512  # fmi2_plant.c: magic, 4 u32, fingerprint, FAIL_LEN text
    bad = bytearray(blob)
    bad[head + 8:head + 16] = struct.pack("<d", math.nan)
    refused(with_checksum(bad))
    # still usable: step on, then roll back with the good blob and repeat the step exactly
    slave.doStep(0.1, 0.1)
    w1 = slave.getReal([w])[0]
    good = slave.deSerializeFMUstate(blob)
    slave.setFMUstate(good)
    slave.doStep(0.1, 0.1)
    assert slave.getReal([w])[0] == w1
    slave.freeFMUstate(good)
    slave.freeFMUstate(state)
    slave.terminate()
    slave.freeInstance()


def native_fmu_fnv(data: bytes) -> int:
    from drillsim.physics.model_file import fnv1a64

    return fnv1a64(data)


def test_calls_in_the_wrong_state_are_fmi2error(plant, tmp_path):
    from fmpy.fmi1 import FMICallException

    slave, vr = _slave(plant, tmp_path)
    slave.instantiate()

    def error(fn, *args):
        with pytest.raises(FMICallException) as info:
            fn(*args)
        assert info.value.status == 3, fn

    error(slave.doStep, 0.0, 0.01)  # before initialization
    error(slave.getReal, [vr["wob"]])  # outputs exist from initialization on
    error(slave.setReal, [vr["internal_step"]], [1.0])  # beyond the case's dt range
    error(slave.exitInitializationMode)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    error(slave.enterInitializationMode)
    error(slave.setupExperiment, None, 0.0, None)
    slave.exitInitializationMode()
    error(slave.setReal, [vr["wob"]], [1.0])  # an output
    error(slave.setReal, [vr["friction_open_hole"]], [3.0])
    error(slave.cancelStep)
    with pytest.raises(FMICallException) as info:  # a step that does not start where it is
        slave.doStep(0.5, 0.01)
    assert info.value.status == 2  # fmi2Discard: nothing changed
    slave.setReal([vr["pump_flow"]], [-1.0])
    with pytest.raises(FMICallException) as info:
        slave.doStep(0.0, 0.01)
    assert info.value.status == 2
    slave.setReal([vr["pump_flow"]], [0.0])
    slave.doStep(0.0, 0.01)  # corrected inputs: the run goes on
    assert slave.getRealStatus(2) == pytest.approx(0.01)  # fmi2LastSuccessfulTime
    slave.terminate()
    error(slave.doStep, 0.01, 0.01)  # after terminate
    slave.reset()  # back to instantiated, start values
    assert slave.getReal([vr["friction_open_hole"]])[0] == native_fmu.bake(CASE).scalars[
        "mu_open"]
    slave.freeInstance()


def test_tunable_parameters_change_the_run_as_the_engine_does(plant, tmp_path):
    """friction and internal step changed at t = 0.3 s in the FMU and in Simulation."""
    slave, vr = _slave(plant, tmp_path)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    sim = Simulation(load_case(CASE))
    hook = 0.97 * sim.static_hook_load_n
    slave.setReal([vr["hook_load"], vr["top_drive_torque"]], [hook, 9000.0])
    for k in range(60):
        if k == 30:
            slave.setReal([vr["friction_cased"], vr["friction_open_hole"],
                           vr["internal_step"]], [0.1, 0.45, 5e-4])
            sim.engine.set_friction(0.1, 0.45)
            sim.dt = 5e-4
        slave.doStep(k * H, H)
        ref = sim.step(hook, 9000.0, 0.0, H)
    got = slave.getReal([vr["top_drive_speed"], vr["surface_torque"]])
    assert close(np.array(got), np.array([ref["top_drive_speed"], ref["surface_torque"]])) \
        <= RTOL
    slave.terminate()
    slave.freeInstance()


def test_lumped_plant_in_fmpy_gives_the_lumped_simulators_outputs(tmp_path):
    """LumpedDrillString.fmu: same ports as DrillString, lumped parameters fixed (one set
    before initialization here), the outputs of drillsim.baseline.lumped.LumpedSimulation."""
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    from drillsim.baseline.lumped import LumpedSimulation

    fmu = native_fmu.export_fmu(CASE, tmp_path / "LumpedDrillString.fmu",
                                model="LumpedDrillString", platforms=["linux64"])
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    vs = {v.name: v for v in md.modelVariables}
    assert [n for n, _, _ in common.PLANT_INPUTS] == [v.name for v in md.modelVariables
                                                      if v.causality == "input"]
    assert [v.name for v in md.modelVariables if v.causality == "output"] == [
        *OUTPUTS, "on_bottom"]
    assert vs["bha_damping"].variability == "fixed"
    assert vs["internal_step"].variability == "tunable" and "friction_cased" not in vs
    damping = 2.0 * float(vs["bha_damping"].start)
    n = round(T_END / H)
    sim = LumpedSimulation(load_case(CASE), {"bha_damping": damping})
    static = sim.static_hook_load_n
    res = simulate_fmu(str(fmu), start_time=0.0, stop_time=T_END, step_size=H,
                       output_interval=H, input=_fmpy_input(static),
                       start_values={"bha_damping": damping}, output=[*OUTPUTS, "on_bottom"])
    ref = [sim.outputs()] + [sim.step(*inputs_at(k * H, static), H) for k in range(n)]
    for name in OUTPUTS:
        if name in ("tool_face_mwd", "static_hook_load"):
            continue
        assert close(res[name], np.array([r[name] for r in ref])) <= RTOL, name
    assert np.all(res["static_hook_load"] == static)
    assert res["top_drive_speed"][-1] > 0.5


def test_mwd_period_change_restarts_the_telemetry_at_that_time(plant, tmp_path):
    """mwd_update_period 20 s -> 1 s at t = 3 s (latency 5 s): the report holds until the
    sample taken at 3 s arrives at 8 s, then follows the new grid 3 + k s, 5 s late."""
    slave, vr = _slave(plant, tmp_path)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["mwd_latency"]], [5.0])
    slave.exitInitializationMode()
    static = slave.getReal([vr["static_hook_load"]])[0]
    slave.setReal([vr["hook_load"], vr["top_drive_torque"]], [0.98 * static, 9000.0])
    tf, mwd = vr["tool_face"], vr["tool_face_mwd"]
    h = 0.05
    true_at: dict[int, float] = {}
    reported: dict[int, float] = {}
    for k in range(200):  # 10 s
        t = round(k * h, 9)
        if k == 60:  # t = 3 s
            held = slave.getReal([mwd])[0]
            slave.setReal([vr["mwd_update_period"]], [1.0])
            assert slave.getReal([mwd])[0] == held
        slave.doStep(t, h)
        true_at[k + 1] = slave.getReal([tf])[0]
        reported[k + 1] = slave.getReal([mwd])[0]
    assert true_at[60 + 20] != true_at[60]  # the tool face turns
    # from 3 s to just before 8 s: the value reported before the change
    assert all(reported[j] == held for j in range(61, 160))
    # at 8 s the sample of 3 s, at 9 s the sample of 4 s (both on communication points)
    assert reported[160] == true_at[60]
    assert reported[180] == true_at[80]
    slave.terminate()
    slave.freeInstance()


# --------------------------------------------------------------------------- C host


def _host_rows(text: str) -> np.ndarray:
    return np.array([[float(x) for x in line.split(",")] for line in text.splitlines()
                     if line and line[0].isdigit()])


def test_c_host_in_an_empty_environment_gives_the_python_outputs(plant, host, tmp_path):
    folder = extract(plant, tmp_path)
    n = 150
    sim = Simulation(load_case(CASE))
    hook, torque, flow = 0.95 * sim.static_hook_load_n, 7000.0, 0.02
    proc = subprocess.run([str(host), "plant", str(folder), native_fmu.guid_of(plant), str(H),
                           str(n), repr(hook), repr(torque), repr(flow)],
                          capture_output=True, text=True, env=env_empty(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    rows = _host_rows(proc.stdout)
    assert rows.shape == (n + 1, 1 + len(OUTPUTS) + 1)
    ref = [sim.outputs()]
    ref += [sim.step(hook, torque, flow, H) for _ in range(n)]
    for j, name in enumerate(OUTPUTS):
        if name in ("tool_face_mwd", "static_hook_load"):
            continue
        assert close(rows[:, 1 + j], np.array([r[name] for r in ref])) <= RTOL, name
    assert np.all(rows[:, 1 + OUTPUTS.index("static_hook_load")] == sim.static_hook_load_n)


def test_c_host_runs_the_lumped_plant_with_the_lumped_simulators_outputs(host, tmp_path):
    from drillsim.baseline.lumped import LumpedSimulation

    fmu = native_fmu.export_fmu(CASE, tmp_path / "LumpedDrillString.fmu",
                                model="LumpedDrillString", platforms=["linux64"])
    folder = extract(fmu, tmp_path)
    sim = LumpedSimulation(load_case(CASE))
    n, hook, torque, flow = 150, 0.95 * sim.static_hook_load_n, 7000.0, 0.02
    proc = subprocess.run([str(host), "plant", str(folder), native_fmu.guid_of(fmu), str(H),
                           str(n), repr(hook), repr(torque), repr(flow)],
                          capture_output=True, text=True, env=env_empty(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    rows = _host_rows(proc.stdout)
    ref = [sim.outputs()] + [sim.step(hook, torque, flow, H) for _ in range(n)]
    for j, name in enumerate(OUTPUTS):
        if name in ("tool_face_mwd", "static_hook_load"):
            continue
        assert close(rows[:, 1 + j], np.array([r[name] for r in ref])) <= RTOL, name
    assert rows[-1, 1 + OUTPUTS.index("top_drive_speed")] > 0.5


def test_sources_recompile_clean_with_sanitizers_and_states_check_in_the_c_host(
        plant, host, tmp_path):
    """sources/ rebuilt with gcc -fsanitize=address,undefined; the host's state checks
    (truncated and corrupted blobs refused, the instance goes on, a restore repeats)."""
    folder = extract(plant, tmp_path)
    src = folder / "sources"
    c_files = sorted(str(p) for p in src.glob("*.c"))
    lib = folder / "binaries" / "linux64" / "DrillString.so"
    proc = subprocess.run(["gcc", "-std=c11", "-O1", "-g", "-fPIC", "-shared",
                           "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
                           "-fvisibility=hidden", "-include", str(src / native_fmu.PRELUDE),
                           "-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
                           f"-I{src}", *c_files, "-o", str(lib), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([str(host), "states", str(folder), native_fmu.guid_of(plant)],
                          capture_output=True, text=True, env=env_empty(), timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == "states ok"
    assert "checksum mismatch" in proc.stderr


def test_a_swapped_model_file_is_refused_at_instantiation(plant, loop_plant, host, tmp_path):
    folder = extract(plant, tmp_path)
    other = zipfile.ZipFile(loop_plant).read("resources/model.dsmodel")
    (folder / "resources" / "model.dsmodel").write_bytes(other)
    proc = subprocess.run([str(host), "plant", str(folder), native_fmu.guid_of(plant), str(H),
                           "1", "0", "0", "0"], capture_output=True, text=True,
                          env=env_empty(), timeout=60)
    assert proc.returncode == 1
    assert "does not belong to the model file" in proc.stderr


def test_200_processes_instantiate_step_free_exit_without_an_abort(plant, host, tmp_path):
    folder = extract(plant, tmp_path)
    guid = native_fmu.guid_of(plant)
    failures = []
    for i in range(200):
        proc = subprocess.run([str(host), "plant", str(folder), guid, str(H), "100",
                               "500000", "5000", "0"], capture_output=True, text=True,
                              env=env_empty(), timeout=60)
        if proc.returncode != 0 or proc.stdout.count("\n") != 101:
            failures.append((i, proc.returncode, proc.stderr[-300:]))
    assert failures == []


# --------------------------------------------------------------------------- closed loop

LOOP_T_STEP, LOOP_SPEED, LOOP_END = 10.0, 2.0 * math.pi, 40.0


def _loop_gains() -> tuple[float, float, float]:
    from drillsim.control.tuning import tune_rig

    sim = Simulation(load_case(LOOP_CASE))
    tn = tune_rig(sim.model, sim.static_hook_load_n)
    return tn.top_drive_kp, tn.top_drive_ti_s, tn.torque_limit_nm


def python_loop(t_step: float, end: float) -> np.ndarray:
    """Simulation + control.TopDrivePI, Jacobi as the C host: rows t, speed, torque."""
    from drillsim.control.blocks import TopDrivePI

    kp, ti, lim = _loop_gains()
    sim = Simulation(load_case(LOOP_CASE))
    hook = sim.static_hook_load_n
    pi = TopDrivePI(kp, ti, torque_limit_nm=lim)
    w = sim.outputs()["top_drive_speed"]
    tq = pi.step(LOOP_SPEED if t_step <= 0.0 else 0.0, w, 0.0)  # the law at init, dt = 0
    rows = [(0.0, w, tq)]
    for k in range(round(end / H)):
        t = k * H
        sp = LOOP_SPEED if t >= t_step - 1e-9 else 0.0
        tq_next = pi.step(sp, w, H)
        w = sim.step(hook, tq, 0.0, H)["top_drive_speed"]
        tq = tq_next
        rows.append(((k + 1) * H, w, tq))
    return np.array(rows)


def torque_equal(got: np.ndarray, want: np.ndarray) -> None:
    """The PI's torque: kp (~5e3 N.m.s/rad) times the speed error, so a speed equal to 1e-9
    relative gives a torque equal to ~1e-9·kp·speed absolute, which is large relative to a
    torque near zero: compared to 1e-9 of kp·set-point speed."""
    kp = _loop_gains()[0]
    assert np.max(np.abs(got - want)) <= RTOL * kp * LOOP_SPEED


def test_c_controller_is_the_python_law(pi_fmu):
    from fmpy import simulate_fmu

    from drillsim.control.blocks import TopDrivePI

    t = np.arange(0.0, 3.0 + 1e-9, H)
    sig = np.array([(ti, 3.0 * math.sin(2.0 * ti), 2.5 * math.cos(1.3 * ti)) for ti in t],
                   dtype=[("time", float), ("top_drive_speed_setpoint", float),
                          ("top_drive_speed", float)])
    kp, ti_s, lim = 4000.0, 0.7, 9000.0  # the limit is reached: anti-windup takes part
    res = simulate_fmu(str(pi_fmu), stop_time=3.0, step_size=H, output_interval=H, input=sig,
                       start_values={"kp": kp, "ti": ti_s, "torque_limit": lim},
                       output=["top_drive_torque"])
    law = TopDrivePI(kp, ti_s, torque_limit_nm=lim)
    ref = [law.step(sig["top_drive_speed_setpoint"][0], sig["top_drive_speed"][0], 0.0)]
    for k in range(len(t) - 1):
        ref.append(law.step(sig["top_drive_speed_setpoint"][k], sig["top_drive_speed"][k], H))
    assert np.max(np.abs(res["top_drive_torque"] - np.array(ref))) <= 1e-9 * lim
    assert np.max(np.abs(res["top_drive_torque"])) == pytest.approx(lim)


def test_closed_loop_in_the_c_host_no_python(loop_plant, pi_fmu, host, tmp_path):
    plant_dir, pi_dir = extract(loop_plant, tmp_path), extract(pi_fmu, tmp_path)
    kp, ti, lim = _loop_gains()
    n = round(LOOP_END / H)
    proc = subprocess.run([str(host), "loop", str(plant_dir), native_fmu.guid_of(loop_plant),
                           str(pi_dir), "TopDrivePI_C", PI_GUID, str(H), str(n),
                           str(LOOP_T_STEP), repr(LOOP_SPEED), repr(kp), repr(ti), repr(lim)],
                          capture_output=True, text=True, env=env_empty(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = _host_rows(proc.stdout)
    ref = python_loop(LOOP_T_STEP, LOOP_END)
    assert rows.shape[0] == ref.shape[0]
    assert close(rows[:, 1], ref[:, 1]) <= RTOL
    torque_equal(rows[:, 2], ref[:, 2])
    assert rows[-1, 1] == pytest.approx(LOOP_SPEED, rel=0.01)  # 60 rpm reached and held


# --------------------------------------------------------------------------- libcosim


def test_libcosim_runs_the_native_plant_and_c_controller(loop_plant, pi_fmu, tmp_path):
    pytest.importorskip("libcosimpy")
    from drillsim.fmi.cosim import run_libcosim
    from drillsim.fmi.ssp import write_ssp

    kp, ti, lim = _loop_gains()
    static = Simulation(load_case(LOOP_CASE)).static_hook_load_n
    end = 5.0
    ssp = write_ssp(tmp_path / "rotary_native.ssp",
                    {"DrillString": loop_plant, "TopDrivePI": pi_fmu},
                    [("DrillString", "top_drive_speed", "TopDrivePI", "top_drive_speed"),
                     ("TopDrivePI", "top_drive_torque", "DrillString", "top_drive_torque")],
                    {"TopDrivePI.kp": kp, "TopDrivePI.ti": ti, "TopDrivePI.torque_limit": lim,
                     "TopDrivePI.top_drive_speed_setpoint": LOOP_SPEED,
                     "DrillString.hook_load": static},
                    stop_time=end, step=H, name="rotary_native")
    res = run_libcosim(ssp)
    ref = python_loop(0.0, end)
    assert close(res["DrillString.top_drive_speed"], ref[1:, 1]) <= RTOL
    torque_equal(res["TopDrivePI.top_drive_torque"], ref[1:, 2])


# --------------------------------------------------------------------------- OMSimulator


def _oms_lua(path: Path, components: dict[str, Path], connections, values: dict[str, float],
             result: Path, end: float, events: tuple[tuple[float, str, float], ...] = ()) -> Path:
    lines = ['oms_setCommandLineOption("--suppressPath=true")',
             'oms_newModel("m")', 'oms_addSystem("m.root", oms_system_wc)']
    for name, fmu in components.items():
        lines.append(f'oms_addSubModel("m.root.{name}", "{fmu}")')
    for a, b in connections:
        lines.append(f'oms_addConnection("m.root.{a}", "m.root.{b}")')
    lines += [f'oms_setResultFile("m", "{result}", 1)', 'oms_setStartTime("m", 0.0)',
              f'oms_setStopTime("m", {end!r})', f'oms_setFixedStepSize("m.root", {H!r})',
              'oms_setSolver("m.root", oms_solver_wc_ma)', 'oms_instantiate("m")']
    lines += [f'oms_setReal("m.root.{k}", {v!r})' for k, v in values.items()]
    lines.append('oms_initialize("m")')
    for t, k, v in events:
        lines += [f'oms_stepUntil("m", {t!r})', f'oms_setReal("m.root.{k}", {v!r})']
    lines += ['oms_simulate("m")', 'oms_terminate("m")', 'oms_delete("m")']
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _read_oms_mat(path: Path) -> dict[str, np.ndarray]:
    """An OMSimulator MAT result (Dymola layout, full float64 precision; the CSV has 12
    digits): ``COMP.var`` -> values, ``time``; rows at a repeated time keep the last."""
    from scipy.io import loadmat

    m = loadmat(str(path))
    rows = [str(r) for r in m["name"]]  # one row per character position (loadmat strips)
    width = max(len(r) for r in rows)
    rows = [r.ljust(width, "\x00") for r in rows]
    names = ["".join(chars).rstrip("\x00 ") for chars in zip(*rows, strict=True)]
    info = m["dataInfo"]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(names):
        if info[0, j] not in (0, 2):  # time (0) and variables (2) are in data_2
            continue
        row = abs(int(info[1, j])) - 1
        sign = -1.0 if info[1, j] < 0 else 1.0
        out[name.removeprefix("m.root.")] = sign * m["data_2"][row]
    t = np.round(out["time"], 6)
    # the last row written at each communication point (oms_stepUntil also writes one at
    # the time it was asked for, off the grid of H)
    last = {key: i for i, key in enumerate(t) if abs(key / H - round(key / H)) < 1e-6}
    rows = np.array([last[key] for key in sorted(last)])
    return {k: v[rows] for k, v in out.items()}


def test_omsimulator_runs_the_native_plant_with_the_python_outputs(plant, omsimulator,
                                                                   tmp_path):
    n = 100
    sim = Simulation(load_case(CASE))
    hook, torque = 0.97 * sim.static_hook_load_n, 9000.0
    lua = _oms_lua(tmp_path / "plant.lua", {"P": plant}, [],
                   {"P.hook_load": hook, "P.top_drive_torque": torque}, tmp_path / "p.mat",
                   n * H)
    proc = subprocess.run([str(omsimulator), str(lua)], capture_output=True, text=True,
                          env=env_empty(), cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "error" not in proc.stdout.lower(), proc.stdout[-2000:]
    res = _read_oms_mat(tmp_path / "p.mat")
    ref = {0.0: sim.outputs()}
    for k in range(n):
        ref[round((k + 1) * H, 9)] = sim.step(hook, torque, 0.0, H)
    times = np.round(res["time"], 9)
    keep = np.array([t in ref for t in times])
    assert keep.sum() >= n
    for name in ("top_drive_speed", "surface_torque", "wob", "bit_depth", "hook_load_measured",
                 "tool_face"):
        got = res[f"P.{name}"][keep]
        want = np.array([ref[t][name] for t in times[keep]])
        assert close(got, want) <= RTOL, name


def test_omsimulator_closed_loop_native_plant_and_c_controller(loop_plant, pi_fmu, omsimulator,
                                                               tmp_path):
    kp, ti, lim = _loop_gains()
    static = Simulation(load_case(LOOP_CASE)).static_hook_load_n
    lua = _oms_lua(tmp_path / "loop.lua", {"P": loop_plant, "C": pi_fmu},
                   [("P.top_drive_speed", "C.top_drive_speed"),
                    ("C.top_drive_torque", "P.top_drive_torque")],
                   {"P.hook_load": static, "C.kp": kp, "C.ti": ti, "C.torque_limit": lim},
                   tmp_path / "loop.mat", LOOP_END,
                   # stepUntil stops at the first step at or past its time: half a step
                   # early lands on T_STEP itself (time is accumulated in steps of H)
                   events=((LOOP_T_STEP - 0.5 * H, "C.top_drive_speed_setpoint", LOOP_SPEED),))
    proc = subprocess.run([str(omsimulator), str(lua)], capture_output=True, text=True,
                          env=env_empty(), cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    res = _read_oms_mat(tmp_path / "loop.mat")
    t, w = res["time"], res["P.top_drive_speed"]
    assert t[-1] == pytest.approx(LOOP_END) and len(t) == round(LOOP_END / H) + 1
    assert np.all(np.abs(w[t < LOOP_T_STEP]) < 1e-6)  # no set point, no rotation
    assert w[-1] == pytest.approx(LOOP_SPEED, rel=0.01)  # 60 rpm reached and held
    # OMSimulator's fixed-step master couples the two FMUs as the C host does (Jacobi:
    # every input from the last communication point): the same loop to 1e-9
    ref = python_loop(LOOP_T_STEP, LOOP_END)
    assert np.allclose(ref[:, 0], t, atol=1e-9)
    assert close(w, ref[:, 1]) <= RTOL
    torque_equal(res["C.top_drive_torque"], ref[:, 2])


def pythonfmu_host_environment() -> dict[str, str]:
    """What a non-Python host needs for the pythonfmu blocks (docs/fmu_hosts.md, section 6):
    this Python's libpython preloaded, its home, the packages, and the system allocator
    (with pymalloc, OMSimulator aborted at Py_FinalizeEx in 7-8 of 20 runs of
    slide_toolface)."""
    import site
    import sysconfig

    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    return {**env_empty(), "LD_PRELOAD": str(lib), "PYTHONHOME": sys.base_prefix,
            "PYTHONPATH": site.getsitepackages()[0], "PYTHONMALLOC": "malloc"}


@pytest.fixture(scope="module")
def standard_systems(standard_fmus_linux64) -> Path:
    """build_fmu.py's FMUs (native plants, pythonfmu blocks; linux64) and the standard
    systems, the run's shared build (tests/conftest.py; read-only)."""
    return standard_fmus_linux64[1]


def test_omsimulator_runs_the_standard_systems_with_pythonfmu_blocks(standard_systems,
                                                                     omsimulator, tmp_path):
    """rotary_step (40 s: 60 rpm reached) and slide_toolface (three short runs: its
    ToolFaceController loads scipy) in OMSimulator with the documented environment: every
    run exits cleanly."""
    env = pythonfmu_host_environment()
    if not Path(env["LD_PRELOAD"]).is_file():
        pytest.skip(f"{env['LD_PRELOAD']} not found: this Python has no shared libpython")
    runs = [("rotary_step", 40.0)] + [("slide_toolface", 5.0)] * 3
    for i, (name, stop) in enumerate(runs):
        result = tmp_path / f"{name}_{i}.csv"
        proc = subprocess.run([str(omsimulator), str(standard_systems / f"{name}.ssp"),
                               f"--stopTime={stop}", f"--resultFile={result}"],
                              capture_output=True, text=True, env=env, cwd=tmp_path,
                              timeout=600)
        assert proc.returncode == 0, (name, i, proc.returncode, proc.stdout[-1500:],
                                      proc.stderr[-1500:])
        data = np.genfromtxt(result, delimiter=",", names=True, deletechars="")
        assert data["time"][-1] == pytest.approx(stop)
        if name == "rotary_step":
            speed = [n for n in data.dtype.names if n.endswith("DrillString.top_drive_speed")]
            assert speed and data[speed[0]][-1] == pytest.approx(LOOP_SPEED, rel=0.02)


# --------------------------------------------------------------------------- CLI


def test_cli_export_fmu_and_bad_input(tmp_path):
    out = tmp_path / "Mine.fmu"
    drillsim = [sys.executable, "-m", "drillsim"]
    proc = subprocess.run([*drillsim, "export-fmu", LOOP_CASE, "-o", str(out),
                           "--platforms", "linux64"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and "wrote" in proc.stdout
    proc = subprocess.run([*drillsim, "export-fmu", "no_such_case", "-o", str(tmp_path / "x.fmu")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.fmu").exists()
    proc = subprocess.run([*drillsim, "export-fmu", LOOP_CASE, "--platforms", "amiga"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "--platforms" in proc.stderr

