"""Shared helpers for the physics and string/case tests.

Unit factors and material constants are written out here on purpose, independent of
``drillsim.units``, so a wrong conversion in the package cannot cancel out in a test.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable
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

BUNDLED_STRINGS = (Path(__file__).resolve().parents[1] / "fmu_src" / "drillsim" / "examples"
                   / "strings")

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
