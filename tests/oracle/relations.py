"""The oracle's own copies of the bit, motor and friction relations (plain Python), so that the
engine's versions are checked against an independent implementation."""

from __future__ import annotations

import math

import numpy as np


def torque_on_bit(aggressiveness: float, wob_n: float, bit_diameter_m: float) -> float:
    """TOB = μ_b·WOB·D_b/3, N·m."""
    return aggressiveness * wob_n * bit_diameter_m / 3.0


def cutting_rate(bit_speed_rad_s: float, tob_nm: float, bit_area_m2: float,
                 compressive_strength_pa: float) -> float:
    """dH/dt = ω_bit·TOB/(A_b·CSF), m/s."""
    return bit_speed_rad_s * tob_nm / (bit_area_m2 * compressive_strength_pa)


def motor_speed(no_load_speed_rad_s: float, differential_pa: float, stall_pa: float) -> float:
    """Rotor speed on the power curve, rad/s (0 at and beyond stall)."""
    speed = no_load_speed_rad_s * (1.0 - differential_pa / stall_pa)
    return speed if speed > 0.0 else 0.0


def normal_force(tension_n: float, d_azi_rad: float, d_inc_rad: float, sin_inc_mean: float,
                 buoyed_weight_n: float) -> float:
    """Side force of one element, N: sqrt((T ΔA sin Ī)² + (T ΔI + W sin Ī)²)."""
    a = tension_n * d_azi_rad * sin_inc_mean
    b = tension_n * d_inc_rad + buoyed_weight_n * sin_inc_mean
    return math.sqrt(a * a + b * b)


def node_normal_forces(tension_n: np.ndarray, d_azi: np.ndarray, d_inc: np.ndarray,
                       sin_inc: np.ndarray, weight_n: np.ndarray, out_node_n: np.ndarray) -> None:
    """Element side forces shared half to each end node, written to out_node_n."""
    out_node_n[:] = 0.0
    for e in range(tension_n.size):
        fn = 0.5 * normal_force(tension_n[e], d_azi[e], d_inc[e], sin_inc[e], weight_n[e])
        out_node_n[e] += fn
        out_node_n[e + 1] += fn


def stribeck_mu(mu_kinetic: float, mu_static: float, speed_m_s: float, v_s: float) -> float:
    """μ(v) = μ_k + (μ_s − μ_k)·exp(−(v/v_s)²)."""
    if mu_static == mu_kinetic:
        return mu_kinetic
    x = speed_m_s / v_s
    return mu_kinetic + (mu_static - mu_kinetic) * math.exp(-x * x)
