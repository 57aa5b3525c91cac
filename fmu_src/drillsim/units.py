"""Unit conversions between SI (inside) and oilfield units (at the edges).

Every factor multiplies an oilfield value to give SI: ``x_si = x_field * FT``.
"""

from __future__ import annotations

import math

FT = 0.3048  # m per ft
IN = 0.0254  # m per in
LBF = 4.4482216152605  # N per lbf
LBM = 0.45359237  # kg per lbm
FTLBF = FT * LBF  # N·m per ft·lbf
PSI = 6894.757293168  # Pa per psi
PPG = 119.8264273  # kg/m³ per lb/gal (US)
LB_PER_FT3 = LBM / FT**3  # kg/m³ per lb/ft³
GPM = 3.785411784e-3 / 60.0  # m³/s per US gal/min
RPM = 2.0 * math.pi / 60.0  # rad/s per rev/min
FT_PER_H = FT / 3600.0  # m/s per ft/h
DEG = math.pi / 180.0  # rad per deg
LBM_FT2 = LBM * FT**2  # kg·m² per lbm·ft²
LBF_PER_IN = LBF / IN  # N/m per lbf/in
G = 9.80665  # m/s², standard gravity
