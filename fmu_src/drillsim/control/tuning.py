"""Automatic tuning of the rig's PI loops from the rig and string (one place, used by the
standalone runner and by ``build_fmu.py``/SSP systems for their default gains).

Method: pole placement on a rigid body 1/(M s) (``control.tune_rigid_body_pi``) with the
effective inertia the loop actually moves within its own time scale 1/ω_c: the top drive (or
block) plus the part of the string a wave reaches in 1/ω_c, i.e. a length min(L, c/ω_c) with
c = √(G/ρ) (torsion) or √(E/ρ) (axial). Slower loops see more of the string.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drillsim.control.blocks import DrillingLimits, limit_gains, tune_hoist_pi, tune_top_drive_pi
from drillsim.errors import DrillsimError
from drillsim.physics.bit import bit_area
from drillsim.physics.model import Model
from drillsim.units import FTLBF, LB_PER_FT3, LBF, PSI


@dataclass(frozen=True)
class RigTuning:
    """Gains and limits of the draw-works and top-drive PI loops (SI)."""

    hoist_kp: float
    hoist_ti_s: float
    hook_load_bias_n: float
    max_hook_load_n: float
    top_drive_kp: float
    top_drive_ti_s: float
    torque_limit_nm: float
    hoist_mass_kg: float
    top_drive_inertia_kgm2: float


def _reached(model: Model, per_length: np.ndarray, wave_speed: float, bandwidth: float) -> float:
    """Sum of ``per_length·length`` over the top min(L, c/ω_c) of the string."""
    reach = min(model.string_length_m, wave_speed / bandwidth)
    s0 = model.mesh.node_s_m[:-1]
    length = model.mesh.elem_length_m
    covered = np.clip(reach - s0, 0.0, length)
    return float(np.sum(per_length * covered))


def tune_rig(model: Model, static_hook_load_n: float) -> RigTuning:
    """PI gains for a case, honouring the ``[controllers]`` overrides."""
    v = model.case.values
    ctl = v["controllers"]
    e_mod = v["string"]["youngs_modulus_psi"] * PSI
    g_mod = v["string"]["shear_modulus_psi"] * PSI
    rho = v["string"]["steel_density_lb_per_ft3"] * LB_PER_FT3
    wh = ctl["hoist_bandwidth_rad_s"]
    wt = ctl["top_drive_bandwidth_rad_s"]
    mass = model.block_mass_kg + _reached(model, rho * model.mesh.elem_area_m2,
                                          math.sqrt(e_mod / rho), wh)
    inertia = model.top_drive_inertia_kgm2 + _reached(model, rho * model.mesh.elem_polar_m4,
                                                      math.sqrt(g_mod / rho), wt)
    hkp, hti = tune_hoist_pi(mass, wh)
    tkp, tti = tune_top_drive_pi(inertia, wt)
    return RigTuning(
        hoist_kp=ctl["hoist_kp"] if ctl["hoist_kp"] is not None else hkp,
        hoist_ti_s=ctl["hoist_ti_s"] if ctl["hoist_ti_s"] is not None else hti,
        hook_load_bias_n=static_hook_load_n,
        max_hook_load_n=v["rig"]["max_hook_load_lbf"] * LBF,
        top_drive_kp=ctl["top_drive_kp"] if ctl["top_drive_kp"] is not None else tkp,
        top_drive_ti_s=ctl["top_drive_ti_s"] if ctl["top_drive_ti_s"] is not None else tti,
        torque_limit_nm=v["rig"]["top_drive_torque_limit_ftlbf"] * FTLBF,
        hoist_mass_kg=mass,
        top_drive_inertia_kgm2=inertia,
    )


def bit_damper_n_s_per_m(model: Model, flow_m3_s: float) -> float:
    """dWOB/dROP of the bit at the motor's no-load speed [N·s/m]: the hoist PI's plant gain on
    bottom (the bit seen by the draw-works as a damper, 3·A_b·CSF/(ω·μ_b·D_b))."""
    if model.motor is None or flow_m3_s <= 0:
        raise DrillsimError("a test on bottom with the motor needs a [motor] section and "
                            "flow > 0", model.case.source, "motor")
    omega = model.motor.speed_per_flow * flow_m3_s
    return 3.0 * bit_area(model.bit_diameter_m) * model.compressive_strength_pa / (
        omega * model.bit_aggressiveness * model.bit_diameter_m)


def _series_compliance(model: Model, modulus_key: str, section: np.ndarray) -> float:
    """Σ L/(modulus·section) over the string's elements, top drive to bit ([1/N] axial with
    the area, [1/(N·m)] torsion with the polar moment)."""
    modulus = model.case.values["string"][modulus_key] * PSI
    return float(np.sum(model.mesh.elem_length_m / (modulus * section)))


def axial_stiffness_n_per_m(model: Model) -> float:
    """Block-to-bit axial stiffness of the string, 1/Σ L/(E·A) [N/m]."""
    return 1.0 / _series_compliance(model, "youngs_modulus_psi", model.mesh.elem_area_m2)


def tune_limits(model: Model) -> DrillingLimits:
    """The autodriller limits of a case's ``[controllers]`` (absent: off, inf), with their
    gains: pole placement at ``limit_bandwidth_rad_s`` on the string's axial stiffness
    (:func:`limit_gains`); ``wob_per_pa`` = 3·(motor torque per Pa)/(μ_b·D_b)
    (TOB = μ_b·WOB·D_b/3), 1 without a motor (no ΔP limit allowed then)."""
    ctl = model.case.values["controllers"]
    wob, dp = ctl["max_wob_lbf"], ctl["max_motor_differential_psi"]
    if dp is not None and model.motor is None:
        raise DrillsimError("a motor differential-pressure limit needs a [motor] section",
                            model.case.source, "controllers.max_motor_differential_psi")
    kp, ti = limit_gains(axial_stiffness_n_per_m(model), ctl["limit_bandwidth_rad_s"])
    per_pa = (1.0 if model.motor is None else
              3.0 * model.motor.torque_per_pa / (model.bit_aggressiveness * model.bit_diameter_m))
    return DrillingLimits(math.inf if wob is None else wob * LBF,
                          math.inf if dp is None else dp * PSI, kp, ti, per_pa)


def reactive_gain_deg_per_pa(model: Model) -> float:
    """Tool-face turn per Pa of motor differential pressure once settled, K_r [deg/Pa, − left]:
    the stator's reactive torque c_T·ΔP (counter-clockwise) over the string's torsional
    compliance Σ L/(G·J) from the top drive (held) to the motor housing. Sliding, the friction
    torque is viscous (it vanishes once the twist has settled), so the settled twist is the
    elastic one. 0 without a motor."""
    if model.motor is None:
        return 0.0
    compliance = _series_compliance(model, "shear_modulus_psi", model.mesh.elem_polar_m4)
    return -math.degrees(model.motor.torque_per_pa * compliance)
