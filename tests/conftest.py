"""Shared helpers for the physics and string/case tests.

Unit factors and material constants are written out here on purpose, independent of
``drillsim.units``, so a wrong conversion in the package cannot cancel out in a test.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

# --------------------------------------------------------------------------- units (SI per field)
FT = 0.3048  # m/ft
IN = 0.0254  # m/in
LBF = 4.4482216152605  # N/lbf
LBM = 0.45359237  # kg/lbm
PSI = 6894.757293168  # Pa/psi
GAL = 3.785411784e-3  # m³ per US gallon
PPG = LBM / GAL  # kg/m³ per lb/gal
GPM = GAL / 60.0  # m³/s per gal/min
FTLBF = FT * LBF  # N·m per ft·lbf
RPM = 2.0 * math.pi / 60.0  # rad/s per rev/min
FT_PER_H = FT / 3600.0  # m/s per ft/h
LBM_FT2 = LBM * FT**2  # kg·m² per lbm·ft²
LBF_PER_IN = LBF / IN  # N/m per lbf/in
GRAV = 9.80665  # m/s²

# --------------------------------------------------------------------------- default material
E_STEEL = 30e6 * PSI  # Pa
G_STEEL = 11.5e6 * PSI  # Pa
RHO_STEEL = 490.0 * LBM / FT**3  # kg/m³
RHO_MUD_10PPG = 10.0 * PPG  # kg/m³
C_AXIAL = math.sqrt(E_STEEL / RHO_STEEL)  # m/s
C_TORSION = math.sqrt(G_STEEL / RHO_STEEL)  # m/s

ROOT = Path(__file__).resolve().parents[1]  # the repository
BUNDLED_STRINGS = ROOT / "fmu_src" / "drillsim" / "examples" / "strings"

# 5 in × 4.276 in drill pipe (strings #1-#3)
DP = {"od_in": 5.0, "id_in": 4.276, "contact_in": 6.5}


def area(od_m: float, id_m: float) -> float:
    """Steel cross-section π/4 (OD² − ID²)."""
    return math.pi / 4.0 * (od_m**2 - id_m**2)


def polar(od_m: float, id_m: float) -> float:
    """Polar second moment π/32 (OD⁴ − ID⁴)."""
    return math.pi / 32.0 * (od_m**4 - id_m**4)


def buoyed_weight_per_m(od_m: float, id_m: float, rho_mud: float = RHO_MUD_10PPG) -> float:
    """w = ρ_steel g A (1 − ρ_mud/ρ_steel), N/m."""
    return RHO_STEEL * GRAV * area(od_m, id_m) * (1.0 - rho_mud / RHO_STEEL)


def read_string_csv(name: str) -> list[dict[str, float | str]]:
    """A bundled string CSV read with the csv module only (not drillsim): rows in field units."""
    rows = []
    with open(BUNDLED_STRINGS / f"{name}.csv", newline="", encoding="utf-8-sig") as fh:
        lines = (line for line in fh if line.strip() and not line.startswith("#"))
        for row in csv.DictReader(lines):
            od = float(row["od_in"])
            idd = float(row["id_in"]) if row["id_in"].strip() else 0.0
            contact = float(row["contact_in"]) if row["contact_in"].strip() else od
            rows.append({"component": row["component"].strip(),
                         "length_ft": float(row["length_ft"]),
                         "od_in": od, "id_in": idd, "contact_in": contact})
    return rows


def case_dict(**sections: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """A case mapping from keyword sections (``rig={...}``), deep-copied so tests can't share."""
    import copy

    return {k: copy.deepcopy(v) for k, v in sections.items()}


def uniform_pipe(length_ft: float = 5000.0) -> list[dict[str, Any]]:
    """Inline components: one uniform drill pipe and a zero-length bit."""
    return [{"component": "drill_pipe", "length_ft": length_ft, **DP},
            {"component": "bit", "length_ft": 0, "od_in": 8.5, "id_in": 0}]


def ideal_pipe_case(length_ft: float = 5000.0, element_length_ft: float = 30.0,
                    block_weight_lbf: float = 0.0, top_drive_inertia_lbm_ft2: float = 0.0,
                    hole_below_bit_ft: float = 100.0) -> dict[str, Any]:
    """Vertical, frictionless, undamped uniform pipe hanging off bottom."""
    return case_dict(
        well={"survey": "vertical", "hole_depth_ft": length_ft + hole_below_bit_ft},
        string={"components": uniform_pipe(length_ft), "element_length_ft": element_length_ft},
        damping={"rayleigh_alpha_per_s": 0.0, "rayleigh_beta_s": 0.0},
        rig={"block_weight_lbf": block_weight_lbf,
             "top_drive_inertia_lbm_ft2": top_drive_inertia_lbm_ft2},
        friction={"cased": 0.0, "open_hole": 0.0},
    )


def run_loop(sim: Any, seconds: float, control_dt: float,
             inputs: Callable[[float, dict[str, float]], tuple[float, float, float]],
             record: Iterable[str] = ()) -> dict[str, np.ndarray]:
    """Closed loop at a fixed control interval: ``inputs(t, last_outputs)`` → (hook, torque,
    flow), held for ``control_dt``. Returns the recorded outputs (and ``t``) sampled after
    every interval."""
    keys = list(record)
    n = int(round(seconds / control_dt))
    out = sim.outputs()
    rec = {k: np.empty(n) for k in keys}
    t = np.empty(n)
    t0 = sim.time
    for k in range(n):
        hook, torque, flow = inputs(t0 + k * control_dt, out)
        out = sim.step(hook, torque, flow, control_dt)
        t[k] = t0 + (k + 1) * control_dt
        for key in keys:
            rec[key][k] = out[key]
    rec["t"] = t
    return rec


@pytest.fixture(scope="session")
def lateral_case():
    """String #1 in the idealized lateral well, off bottom, default friction (μ 0.3 open hole)."""
    from drillsim.case import parse_case

    return parse_case(case_dict(well={"survey": "lateral", "hole_depth_ft": 5100.0},
                                string={"components": "string1_dp_motor"}))


# --------------------------------------------------------------------------- pytest-xdist
# The README's command runs the suite on every core (pytest-xdist, ``--dist loadgroup``). A
# test that uses a module- or class-scoped fixture, or a session fixture of a test module,
# goes to the same worker as every other user of that fixture, so the fixture is still built
# once; the other tests are handed out one by one. The shared builds below are built once per
# run whatever the worker, under a file lock.


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under pytest-xdist's loadgroup, group each test (``xdist_group``) by the test modules
    that register its module-, class- or session-scoped fixtures (a fixture imported into
    another module is registered, and built, there again)."""
    if not getattr(config.option, "loadgroup", False):  # set in the workers
        return
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        owners = set()
        for defs in info.name2fixturedefs.values():  # every fixture the test needs, closed
            fixdef = defs[-1]  # the one this test gets
            module = fixdef.baseid.split("::")[0]  # conftest.py's: its folder; plugins': ""
            if fixdef.scope != "function" and module.endswith(".py"):
                owners.add(Path(module).stem)
        if owners:
            item.add_marker(pytest.mark.xdist_group("+".join(sorted(owners))))


def _run_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of this test run that every xdist worker of it sees (the parent of the
    workers' base temps), else the session's base temp."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@contextlib.contextmanager
def _run_lock(tmp_path_factory: pytest.TempPathFactory, name: str) -> Iterator[Path]:
    """An exclusive lock on ``name`` for this run (all xdist workers); yields the shared
    folder ``name`` in the run folder. Without ``fcntl`` (Windows) the folder is per worker."""
    try:
        import fcntl
    except ImportError:  # each worker builds its own
        folder = tmp_path_factory.getbasetemp() / name
        folder.mkdir(exist_ok=True)
        yield folder
        return
    folder = _run_folder(tmp_path_factory) / name
    folder.mkdir(exist_ok=True)
    with open(folder.with_suffix(".lock"), "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield folder
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def once_per_run(tmp_path_factory: pytest.TempPathFactory, name: str,
                 make: Callable[[Path], str]) -> tuple[Path, str]:
    """``make(folder)`` once per test run for ``name`` (the first xdist worker to ask does it,
    the others wait for it); returns (folder, the text ``make`` returned). A failure fails
    every later caller with its message, without trying again."""
    with _run_lock(tmp_path_factory, name) as folder:
        done, failed = folder.with_suffix(".done"), folder.with_suffix(".failed")
        if failed.is_file():
            pytest.fail(f"{name}, made earlier in this run, failed:\n"
                        + failed.read_text(encoding="utf-8"))
        if not done.is_file():
            try:
                note = make(folder)
            except (Exception, pytest.fail.Exception) as exc:
                failed.write_text(f"{type(exc).__name__}: {exc}", encoding="utf-8")
                raise
            done.write_text(note, encoding="utf-8")
        return folder, done.read_text(encoding="utf-8")


def build_fmus_once(tmp_path_factory: pytest.TempPathFactory, name: str,
                    build_args: list[str], timeout: float = 600.0, in_out: bool = False,
                    systems: bool = True) -> tuple[Path, Path, list[str]]:
    """``build_fmu.py --out FOLDER/fmu BUILD_ARGS`` (a subprocess; working directory the
    repository, or with ``in_out`` the output folder) and, with ``systems``, the standard
    systems (``drillsim.fmi.ssp.standard_systems``) in ``FOLDER/ssp``, once per test run
    (:func:`once_per_run`); returns (FMU folder, SSP folder, the systems' file names in the
    order written). The folders are shared: copy a file before changing it."""

    def make(folder: Path) -> str:
        fmu_dir = folder / "fmu"
        fmu_dir.mkdir(exist_ok=True)
        proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--out",
                               str(fmu_dir), *build_args], cwd=fmu_dir if in_out else ROOT,
                              capture_output=True, text=True, timeout=timeout)
        if proc.returncode != 0:
            pytest.fail(f"build_fmu.py failed:\n{proc.stdout[-1000:]}{proc.stderr[-3000:]}")
        if not systems:
            return ""
        from drillsim.fmi.ssp import standard_systems

        return "\n".join(p.name for p in standard_systems(fmu_dir, folder / "ssp"))

    folder, names = once_per_run(tmp_path_factory, name, make)
    return folder / "fmu", folder / "ssp", names.split("\n") if names else []


@pytest.fixture(scope="session")
def standard_fmus_linux64(tmp_path_factory: pytest.TempPathFactory
                          ) -> tuple[Path, Path, list[str]]:
    """(FMU folder, SSP folder, systems): ``build_fmu.py --platforms linux64`` (native plants,
    pythonfmu blocks) and the standard systems, built once per run for every test file that
    runs them (test_ssp_portable, test_byoc, test_native_fmu). Read-only."""
    return build_fmus_once(tmp_path_factory, "standard_fmus_linux64", ["--platforms", "linux64"])
