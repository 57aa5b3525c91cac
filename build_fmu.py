"""Build the drillsim FMUs (FMI 2.0 co-simulation): the native plants DrillString and
LumpedDrillString (the SCADA 4-DOF baseline) and the pythonfmu blocks HoistPI, TopDrivePI,
ToolFaceController, TorqueRocking, Schedule, FrictionEstimator and ToolFaceTuner.

    python build_fmu.py [--out build/fmu] [--case appalachia]
                        [--platforms linux64,win64,darwin64] [--python-plants]

The plants are native (``drillsim.fmi.native_fmu``): the C engine with a C wrapper, the case
baked at export into ``resources/model.dsmodel``, binaries for every platform of
``--platforms``; no Python in the process that runs them. ``--case`` is that case (the
standard SSP systems export the plant again for their own cases, ``drillsim.fmi.ssp``).
``--python-plants`` builds the former pythonfmu plants instead (the ``case`` String
parameter), for comparison.

Every pythonfmu block bundles the same copy of the ``drillsim`` package and of
``drillsim_fmu_common`` (so it runs where drillsim is not installed, and several of them share
one process), plus ``drillsim_fmu_defaults.json``: the default parameters, i.e. the PI gains
tuned for the case (``drillsim.control.tuning.tune_rig``). The model descriptions carry SI units
with oilfield display units; each built FMU is checked with ``fmpy.validate_fmu`` and the build
fails if it reports a problem.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent
FMU_SRC = ROOT / "fmu_src"
CONTROLLERS = ROOT / "controllers"
PACKAGE = FMU_SRC / "drillsim"
COMMON = FMU_SRC / "drillsim_fmu_common.py"
DEFAULTS_FILE = "drillsim_fmu_defaults.json"
DEFAULT_CASE = "appalachia"
DEFAULT_OUT = Path("build") / "fmu"

#: FMU name (= slave class = model identifier) -> slave module (unique module names): the
#: pythonfmu blocks, which controller designers swap.
SLAVES: dict[str, Path] = {
    "HoistPI": CONTROLLERS / "drillsim_hoist_pi_fmu.py",
    "TopDrivePI": CONTROLLERS / "drillsim_top_drive_pi_fmu.py",
    "ToolFaceController": CONTROLLERS / "drillsim_tool_face_fmu.py",
    "Schedule": CONTROLLERS / "drillsim_schedule_fmu.py",
    "TorqueRocking": CONTROLLERS / "drillsim_torque_rocking_fmu.py",
    "FrictionEstimator": CONTROLLERS / "drillsim_friction_estimator_fmu.py",
    "ToolFaceTuner": CONTROLLERS / "drillsim_tool_face_tuner_fmu.py",
}
#: The plants: native by default (drillsim.fmi.native_fmu), pythonfmu with --python-plants.
NATIVE_PLANTS = ("DrillString", "LumpedDrillString")
PYTHON_PLANTS: dict[str, Path] = {
    "DrillString": FMU_SRC / "drillstring_fmu.py",
    "LumpedDrillString": FMU_SRC / "drillsim_lumped_fmu.py",
}
FMI_OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc", "*.egg-info")


class BuildError(RuntimeError):
    """A build step failed; the message says which FMU and why."""


def default_parameters(case_name: str = DEFAULT_CASE) -> dict[str, dict[str, Any]]:
    """Default parameters of every FMU for one case (what ``drillsim run`` would use)."""
    from drillsim.baseline.lumped import fmu_defaults as lumped_fmu_defaults
    from drillsim.case import load_case
    from drillsim.control.runner import case_schedule
    from drillsim.control.tuning import tune_rig
    from drillsim.fmi.ssp import hoist_limit_parameters, tool_face_parameters
    from drillsim.physics.simulator import Simulation

    case = load_case(case_name)
    case_schedule(case)  # the Schedule FMU's default table must load too
    sim = Simulation(case)
    tn = tune_rig(sim.model, sim.static_hook_load_n)
    ctl = case.values["controllers"]
    tool_face: dict[str, Any] = tool_face_parameters(case, sim.model)
    for key, name in (("tool_face_gain", "gain"), ("tool_face_settle_factor", "settle_factor")):
        if ctl[key] is not None:
            tool_face[name] = ctl[key]
    if ctl["tool_face_dead_time_s"] is not None:
        tool_face["dead_time"] = ctl["tool_face_dead_time_s"]
    if ctl["tool_face_time_constant_s"] is not None:
        tool_face["time_constant"] = ctl["tool_face_time_constant_s"]
    defaults = {
        # internal_step, mwd_* and tool_face_offset stay unset: they follow the case chosen
        "DrillString": {"case": case_name},
        "HoistPI": {"kp": tn.hoist_kp, "ti": tn.hoist_ti_s,
                    "hook_load_bias": tn.hook_load_bias_n, "max_hook_load": tn.max_hook_load_n,
                    **hoist_limit_parameters(sim.model)},
        "TopDrivePI": {"kp": tn.top_drive_kp, "ti": tn.top_drive_ti_s,
                       "torque_limit": tn.torque_limit_nm},
        "ToolFaceController": tool_face,
        "FrictionEstimator": {"case": case_name},
        # the map is the bundled Appalachia one whatever the case: compute one for another
        # case with drillsim.autotune.tuner.compute_map and set tau_map
        "ToolFaceTuner": {"case": case_name,
                          "prior_mu_open": case.value("friction", "open_hole")},
        "Schedule": {"table": case_name},
        "LumpedDrillString": lumped_fmu_defaults(case_name),
    }
    # 12 significant digits: the start values in modelDescription.xml (16 digits) then read
    # back as exactly the values the FMU uses.
    return {fmu: {k: float(f"{v:.12g}") if isinstance(v, float) else v for k, v in d.items()}
            for fmu, d in defaults.items()}


def _check_model_description(name: str, xml: bytes) -> bytes:
    """Check the contract pythonfmu does not enforce; return the description re-indented."""
    root = ET.fromstring(xml)
    problems = []
    for sv in root.iter("ScalarVariable"):
        var = sv.get("name")
        real = sv.find("Real")
        if real is not None and not real.get("unit"):
            problems.append(f"{var}: Real without unit")
        if sv.get("causality") == "output" and sv.get("initial") != "exact":
            problems.append(f"{var}: output without initial=\"exact\"")
        if sv.find("String") is not None and sv.get("variability") in (None, "continuous"):
            problems.append(f"{var}: String variable must not be continuous")
    if root.find("UnitDefinitions") is None:
        problems.append("no UnitDefinitions")
    if problems:
        raise BuildError(f"{name}: modelDescription.xml: " + "; ".join(problems))
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _rewrite_model_description(name: str, fmu: Path) -> None:
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = _check_model_description(name, data)
            dst.writestr(item, data, compress_type=zipfile.ZIP_DEFLATED)
    tmp.replace(fmu)


def _stage(folder: Path, defaults: dict[str, Any]) -> list[Path]:
    """The project files every FMU carries: drillsim, the common helper, the defaults."""
    pkg = folder / "drillsim"
    shutil.copytree(PACKAGE, pkg, ignore=_IGNORE)
    common = folder / COMMON.name
    shutil.copy2(COMMON, common)
    dfile = folder / DEFAULTS_FILE
    dfile.write_text(json.dumps(defaults, indent=2) + "\n", encoding="utf-8")
    return [pkg, common, dfile]


def build_one(name: str, out_dir: Path, project_files: list[Path]) -> Path:
    """Build ``name``.fmu into ``out_dir`` from its slave module and the project files."""
    from fmpy.validation import validate_fmu
    from pythonfmu.builder import FmuBuilder

    script = {**SLAVES, **PYTHON_PLANTS}[name]
    try:
        built = Path(FmuBuilder.build_FMU(script, dest=out_dir, project_files=project_files,
                                          **FMI_OPTIONS))
    except Exception as exc:
        raise BuildError(f"{name}: pythonfmu build of {script} failed: {exc}") from exc
    if built.name != f"{name}.fmu":
        raise BuildError(f"{name}: expected {name}.fmu, pythonfmu wrote {built.name}")
    _rewrite_model_description(name, built)
    problems = validate_fmu(str(built))
    if problems:
        raise BuildError(f"{name}: fmpy validate: " + "; ".join(problems))
    return built


def build_native(name: str, out_dir: Path, case: str,
                 platforms: tuple[str, ...] | None = None) -> Path:
    """The native plant ``name`` for ``case`` (bundled name or path) into ``out_dir``."""
    from fmpy.validation import validate_fmu

    from drillsim.errors import DrillsimError
    from drillsim.fmi.native_fmu import DEFAULT_PLATFORMS, export_fmu

    try:
        built = export_fmu(case, out_dir / f"{name}.fmu", model=name,
                           platforms=platforms or DEFAULT_PLATFORMS)
    except DrillsimError as exc:
        raise BuildError(f"{name}: native build failed: {exc}") from exc
    problems = validate_fmu(str(built))
    if problems:
        raise BuildError(f"{name}: fmpy validate: " + "; ".join(problems))
    return built


def build_all(out_dir: str | Path = DEFAULT_OUT, case: str | None = None,
              platforms: tuple[str, ...] | None = None,
              python_plants: bool = False) -> list[Path]:
    """Build the pythonfmu blocks of ``SLAVES`` and the plants into ``out_dir``; returns
    their paths. ``case``: the default case (bundled name or path): the plants' baked case
    and the one the blocks' parameters are tuned for. ``platforms``: of the native plants
    (default all of drillsim.fmi.native_fmu.PLATFORMS); ``python_plants``: pythonfmu plants."""
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    for path in (str(CONTROLLERS), str(FMU_SRC)):  # slave modules import these at build time
        if path not in sys.path:
            sys.path.insert(0, path)
    case_name = case or DEFAULT_CASE
    defaults = default_parameters(case_name)
    built = []
    with tempfile.TemporaryDirectory(prefix="drillsim_fmu_") as tmp:
        project_files = _stage(Path(tmp), defaults)
        if python_plants:
            built.append(build_one("DrillString", out, project_files))
        else:
            built.append(build_native("DrillString", out, case_name, platforms))
        for name in SLAVES:
            built.append(build_one(name, out, project_files))
        if python_plants:
            built.append(build_one("LumpedDrillString", out, project_files))
        else:
            built.append(build_native("LumpedDrillString", out, case_name, platforms))
    return built


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default build/fmu)")
    ap.add_argument("--case", default=DEFAULT_CASE,
                    help=f"default case of the FMUs (default {DEFAULT_CASE})")
    ap.add_argument("--platforms", default=None,
                    help="native plants: comma-separated FMI platforms (default "
                    "linux64,win64,darwin64)")
    ap.add_argument("--python-plants", action="store_true",
                    help="build the pythonfmu plants instead of the native ones")
    args = ap.parse_args(argv)
    try:
        from drillsim.fmi.native_fmu import parse_platforms

        platforms = parse_platforms(args.platforms) if args.platforms else None
        for path in build_all(args.out, args.case, platforms, args.python_plants):
            print(f"built {path}")
    except (BuildError, ValueError) as exc:
        print(f"build_fmu: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
