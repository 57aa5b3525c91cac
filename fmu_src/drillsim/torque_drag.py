"""Soft-string torque and drag (Johancsik 1984) with the tool joints (nodes) as contact points.

Sign conventions: tension positive; ΔI = I_top − I_bottom of an element; ΔA the wrapped
azimuth difference top − bottom in (−π, π]. Friction opposes the contact point's velocity
(axial u̇, tangential r_c·θ̇).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit


@jit
def normal_force(tension_n: float, d_azi_rad: float, d_inc_rad: float, sin_inc_mean: float,
                 buoyed_weight_n: float) -> float:
    """Side force of one element, N: sqrt((T ΔA sin Ī)² + (T ΔI + W sin Ī)²)."""
    a = tension_n * d_azi_rad * sin_inc_mean
    b = tension_n * d_inc_rad + buoyed_weight_n * sin_inc_mean
    return math.sqrt(a * a + b * b)


@jit
def node_normal_forces(tension_n: np.ndarray, d_azi: np.ndarray, d_inc: np.ndarray,
                       sin_inc: np.ndarray, weight_n: np.ndarray, out_node_n: np.ndarray) -> None:
    """Element side forces shared half to each end node (tool joint), written to out_node_n."""
    out_node_n[:] = 0.0
    for e in range(tension_n.size):
        fn = 0.5 * normal_force(tension_n[e], d_azi[e], d_inc[e], sin_inc[e], weight_n[e])
        out_node_n[e] += fn
        out_node_n[e + 1] += fn


@jit
def stribeck_mu(mu_kinetic: float, mu_static: float, speed_m_s: float, v_s: float) -> float:
    """μ(VEL) = μ_k + (μ_s − μ_k)·exp(−(VEL/v_s)²); equals μ_k when μ_s = μ_k."""
    if mu_static == mu_kinetic:
        return mu_kinetic
    x = speed_m_s / v_s
    return mu_kinetic + (mu_static - mu_kinetic) * math.exp(-x * x)


def wrap_pi(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap to (−π, π]."""
    out = np.mod(angle_rad + np.pi, 2.0 * np.pi) - np.pi
    return np.where(out <= -np.pi, out + 2.0 * np.pi, out)


def element_geometry(inc_rad: np.ndarray, azi_rad: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per-element ΔI, ΔA (top − bottom), mean inclination's sine and cosine from node angles.

    Across a vertical node (inclination 0, azimuth undefined) ΔA is taken as 0.
    """
    d_inc = inc_rad[:-1] - inc_rad[1:]
    d_azi = wrap_pi(azi_rad[:-1] - azi_rad[1:])
    vertical = (np.abs(np.sin(inc_rad[:-1])) < 1e-9) | (np.abs(np.sin(inc_rad[1:])) < 1e-9)
    d_azi = np.where(vertical, 0.0, d_azi)
    inc_mean = 0.5 * (inc_rad[:-1] + inc_rad[1:])
    return d_inc, d_azi, np.sin(inc_mean), np.cos(inc_mean)
