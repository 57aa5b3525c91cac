"""Design of the sampled move-and-wait tool-face controller from a FOPDT model (python-control).

**Plant.** Top-drive angle θ → tool face y, first order plus dead time:
``G(s) = K·e^(−T_d·s)/(τ·s + 1)`` (K: degrees of tool face per degree of top-drive turn once
settled; 1 for an ideal string, below 1 when friction traps part of a move, as the sliding
step test measures).

**Controller** (:class:`drillsim.control.ToolFaceController`). At decision k it reads the
tool-face error e_k = r − y_meas and turns the top drive by ``gain·e_k``; it then waits
``W = T_d + settle_factor·τ`` after the move and decides again on the first MWD sample taken
after that wait, which arrives ``latency`` later. In discrete time, with the decision period

    h = T_move + W + P/2 + L      (P: MWD update period, its mean wait; L: latency)

the controller is an accumulator ``C(z) = g·z/(z − 1)`` (θ_k = θ_(k−1) + g·e_k; integral action,
so no steady-state error to a set-point step) and the plant seen at the decision instants is
the ZOH discretisation of G with the delay ``D = T_d + L + T_move/2`` (the sample the
decision uses is L old; a move of duration T_move acts, on average, at its middle). With
``D = (d + δ)·h``, 0 ≤ δ < 1 and ``a = e^(−h/τ)`` (modified z-transform):

    G(z) = K·(b₁·z + b₂) / (z^(d+1)·(z − a)),   b₁ = 1 − a^(1−δ),   b₂ = a^(1−δ) − a.

**Design** (:func:`design_tool_face`). For each settle factor on a grid, the loop gain g·K is
the largest ≤ 1 (1 = deadbeat when the plant has settled) whose phase margin
(``control.margin``) is at least the target (default 60°); among those designs the one that
brings a set-point step into the band (default ±15° of a 90° step) soonest, and keeps it
there, wins (ties: the longer wait). The law's ``gain`` is then g = (g·K)/K.

When the plant has settled between decisions (W ≫ τ, h > D), ``L(z) → g·K/(z − 1)`` and the
phase margin is 90° − asin(g·K/2)·180/π: 60° at deadbeat, so a well-settled loop meets a 60°
target with its full gain; a shorter wait trusts unsettled samples and must turn less.

SI units: seconds, degrees (tool face and angles of a move), rpm only in the move-profile
keywords that mirror ``ToolFaceController``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .case import Case
from .errors import DrillsimError

__all__ = ["FopdtPlant", "ToolFaceDesign", "decision_period_s", "design_from_case",
           "design_tool_face", "frequency_response", "loop_margins", "loop_transfer_function",
           "move_time_s", "override_design", "plant_transfer_function"]

#: Settle factors the design searches (wait = T_d + factor·τ).
SETTLE_FACTORS = tuple(np.round(np.arange(0.0, 6.01, 0.1), 3))
#: Largest loop gain g·K considered: 1 = deadbeat once the plant has settled.
MAX_LOOP_GAIN = 1.0
#: Decisions simulated to find the time into the band.
_DECISIONS = 80


def _check(value: float, name: str, *, positive: bool = False) -> float:
    x = float(value)
    if not math.isfinite(x) or x < 0.0 or (positive and x == 0.0):
        rule = "> 0" if positive else ">= 0"
        raise DrillsimError(f"must be finite and {rule}, got {value!r}", where=name)
    return x


@dataclass(frozen=True)
class FopdtPlant:
    """Top-drive angle → tool face, ``K·e^(−T_d s)/(τ s + 1)``; K [deg/deg], times [s]."""

    dead_time_s: float
    time_constant_s: float
    gain: float = 1.0

    def __post_init__(self) -> None:
        _check(self.dead_time_s, "dead_time_s")
        _check(self.time_constant_s, "time_constant_s")
        _check(self.gain, "plant_gain", positive=True)


def move_time_s(move_deg: float, max_speed_rpm: float = 10.0,
                acceleration_rpm_per_s: float = 10.0) -> float:
    """Duration [s] of a trapezoidal (or triangular) top-drive move of ``move_deg``."""
    angle = abs(move_deg) / 360.0 * 60.0  # in rpm·s (1 rpm for 1 s turns 6 deg)
    v, a = max_speed_rpm, acceleration_rpm_per_s
    if angle >= v * v / a:
        return angle / v + v / a
    return 2.0 * math.sqrt(angle / a)


def decision_period_s(plant: FopdtPlant, settle_factor: float, mwd_period_s: float,
                      mwd_latency_s: float, move_s: float) -> float:
    """Mean time between two decisions [s]: move, wait, half an MWD period, latency."""
    wait = plant.dead_time_s + settle_factor * plant.time_constant_s
    return move_s + wait + 0.5 * mwd_period_s + mwd_latency_s


def plant_transfer_function(plant: FopdtPlant, period_s: float, delay_s: float):
    """ZOH discretisation of ``K·e^(−delay·s)/(τs + 1)`` at ``period_s`` (module docstring),
    as a ``control.TransferFunction`` with ``dt = period_s``."""
    import control

    h = _check(period_s, "period_s", positive=True)
    delay = _check(delay_s, "delay_s")
    d = int(math.floor(delay / h + 1e-12))
    frac = max(0.0, delay / h - d)
    a = math.exp(-h / plant.time_constant_s) if plant.time_constant_s > 0 else 0.0
    a_frac = a ** (1.0 - frac) if a > 0 else 0.0
    b1, b2 = 1.0 - a_frac, a_frac - a
    den = np.polymul(np.r_[1.0, np.zeros(d + 1)], [1.0, -a])  # z^(d+1)·(z − a)
    return control.tf([plant.gain * b1, plant.gain * b2], den, dt=h)


def loop_transfer_function(plant: FopdtPlant, gain: float, period_s: float, delay_s: float):
    """Open loop ``C(z)·G(z)`` with the accumulator ``C = gain·z/(z − 1)``."""
    import control

    c = control.tf([gain, 0.0], [1.0, -1.0], dt=period_s)
    return control.minreal(c * plant_transfer_function(plant, period_s, delay_s), verbose=False)


def frequency_response(loop, n: int = 4000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ω [rad/s], |L|, unwrapped phase [deg]) of a discrete loop on (0, π/dt], log-spaced."""
    h = float(loop.dt)
    w = np.logspace(math.log10(math.pi / h) - 5.0, math.log10(math.pi / h), n)
    val = np.asarray(loop(np.exp(1j * w * h)), dtype=complex).ravel()
    return w, np.abs(val), np.degrees(np.unwrap(np.angle(val)))


def loop_margins(loop) -> tuple[float, float, float]:
    """(phase margin [deg], gain margin [-], gain crossover [rad/s]) of a discrete loop.

    The phase margin is python-control's (``control.stability_margins``); the gain margin is
    taken at the first phase crossover of −180° above ω = 0 on the grid of
    :func:`frequency_response` (python-control counts the accumulator's pole at z = 1 as a
    crossover at ω = 0 and reports a gain margin of 0 there). inf where there is none.
    """
    import control

    _, pm, _, _, wc, _ = control.stability_margins(loop)
    pm = float(pm) if pm is not None and np.isfinite(pm) else math.inf
    w, mag, phase = frequency_response(loop)
    below = np.nonzero(phase <= -180.0 + 1e-6)[0]
    gm = 1.0 / float(mag[below[0]]) if len(below) else math.inf
    return pm, gm, float(wc) if wc is not None and np.isfinite(wc) else math.nan


def _steps_into_band(plant: FopdtPlant, loop_gain: float, h: float, delay: float,
                     band: float) -> float:
    """Decisions until a unit set-point step stays within ``band`` (inf: never)."""
    import control

    closed = control.feedback(loop_transfer_function(plant, loop_gain / plant.gain, h, delay))
    resp = control.step_response(closed, T=np.arange(_DECISIONS + 1) * h)
    err = np.abs(1.0 - np.asarray(resp.outputs).ravel())
    outside = np.nonzero(err > band)[0]
    if len(outside) == 0:
        return 0.0
    last = int(outside[-1])
    return math.inf if last >= _DECISIONS - 5 else float(last + 1)


def _gain_for_margin(plant: FopdtPlant, h: float, delay: float, target_deg: float) -> float:
    """Largest loop gain g·K ≤ MAX_LOOP_GAIN with a phase margin ≥ ``target_deg``.

    The phase of the loop does not depend on its gain: the crossover that gives the target
    margin is where the phase of the unit-gain loop is −180° + target, and the gain puts
    |L| = 1 there.
    """
    w, mag, phase = frequency_response(loop_transfer_function(plant, 1.0 / plant.gain, h,
                                                              delay))
    at = np.nonzero(phase <= -180.0 + target_deg)[0]
    if len(at) == 0:  # the phase never gets there: any gain meets the margin
        return MAX_LOOP_GAIN
    i = int(at[0])
    if i == 0:
        return 0.0
    # interpolate the crossover between grid points i-1, i
    f = (phase[i - 1] - (-180.0 + target_deg)) / (phase[i - 1] - phase[i])
    m = mag[i - 1] + f * (mag[i] - mag[i - 1])
    return min(MAX_LOOP_GAIN, 1.0 / m)


@dataclass(frozen=True)
class ToolFaceDesign:
    """A designed move-and-wait controller and its margins (SI: s, deg)."""

    plant: FopdtPlant
    gain: float  #: law gain g: fraction of the tool-face error turned per move
    settle_factor: float  #: wait = T_d + settle_factor·τ after a move
    loop_gain: float  #: g·K
    decision_period_s: float
    delay_s: float  #: T_d + latency + half a move
    phase_margin_deg: float
    gain_margin: float
    crossover_rad_s: float
    target_phase_margin_deg: float
    decisions_into_band: float
    mwd_period_s: float
    mwd_latency_s: float
    method: str = field(default="discrete accumulator on the ZOH FOPDT model (python-control)")

    @property
    def wait_s(self) -> float:
        return self.plant.dead_time_s + self.settle_factor * self.plant.time_constant_s

    @property
    def time_into_band_s(self) -> float:
        """Predicted time for a set-point step to enter the band and stay [s]."""
        return self.decisions_into_band * self.decision_period_s

    def loop(self):
        """The designed open loop ``C(z)G(z)`` (``control.TransferFunction``)."""
        return loop_transfer_function(self.plant, self.gain, self.decision_period_s,
                                      self.delay_s)

    def controller_kwargs(self) -> dict[str, float]:
        """Keywords of :class:`drillsim.control.ToolFaceController` for this design."""
        return {"dead_time_s": self.plant.dead_time_s,
                "time_constant_s": self.plant.time_constant_s,
                "gain": self.gain, "settle_factor": self.settle_factor,
                "mwd_latency_s": self.mwd_latency_s}

    def summary(self) -> dict[str, Any]:
        return {"plant_gain": self.plant.gain, "dead_time_s": self.plant.dead_time_s,
                "time_constant_s": self.plant.time_constant_s, "gain": self.gain,
                "settle_factor": self.settle_factor, "wait_s": self.wait_s,
                "decision_period_s": self.decision_period_s,
                "phase_margin_deg": self.phase_margin_deg, "gain_margin": self.gain_margin,
                "predicted_time_into_band_s": self.time_into_band_s, "method": self.method}


def design_tool_face(plant: FopdtPlant, *, mwd_period_s: float, mwd_latency_s: float,
                     phase_margin_deg: float = 60.0, band_fraction: float = 15.0 / 90.0,
                     typical_move_deg: float = 90.0, max_speed_rpm: float = 10.0,
                     acceleration_rpm_per_s: float = 10.0,
                     settle_factors: tuple[float, ...] = SETTLE_FACTORS) -> ToolFaceDesign:
    """Gain and wait of the move-and-wait law for ``plant`` (module docstring).

    ``phase_margin_deg`` in (0, 90); ``band_fraction``: the band as a fraction of the step
    (15/90: ±15° after a 90° set-point change); ``typical_move_deg``: the move whose duration
    enters the decision period and the delay.
    """
    p = _check(mwd_period_s, "mwd_period_s", positive=True)
    lat = _check(mwd_latency_s, "mwd_latency_s")
    target = float(phase_margin_deg)
    if not 0.0 < target < 90.0:
        raise DrillsimError(f"must be in (0, 90) deg, got {phase_margin_deg!r}",
                            where="phase_margin_deg")
    band = _check(band_fraction, "band_fraction", positive=True)
    best: tuple[float, float, float, float, float, float] | None = None
    for factor in settle_factors:
        move = move_time_s(typical_move_deg / plant.gain, max_speed_rpm, acceleration_rpm_per_s)
        h = decision_period_s(plant, factor, p, lat, move)
        delay = plant.dead_time_s + lat + 0.5 * move
        loop_gain = _gain_for_margin(plant, h, delay, target)
        if loop_gain <= 0.0:
            continue
        n = _steps_into_band(plant, loop_gain, h, delay, band)
        score = n * h
        if best is None or score <= best[0] * (1.0 + 1e-9):
            best = (score, float(factor), loop_gain, h, delay, n)
    if best is None or not math.isfinite(best[0]):
        raise DrillsimError(f"no settle factor in {settle_factors[0]}..{settle_factors[-1]} "
                            f"reaches a {target} deg phase margin", where="phase_margin_deg")
    _, factor, loop_gain, h, delay, n = best
    pm, gm, wc = loop_margins(loop_transfer_function(plant, loop_gain / plant.gain, h, delay))
    return ToolFaceDesign(plant=plant, gain=float(loop_gain / plant.gain),
                          settle_factor=factor, loop_gain=float(loop_gain),
                          decision_period_s=float(h), delay_s=float(delay),
                          phase_margin_deg=pm, gain_margin=gm, crossover_rad_s=wc,
                          target_phase_margin_deg=target, decisions_into_band=float(n),
                          mwd_period_s=p, mwd_latency_s=lat)


def design_from_case(case: Case) -> ToolFaceDesign:
    """The design for a case's ``[controllers]`` tool-face keys and ``[mwd]`` timing.

    Needs ``tool_face_dead_time_s`` and ``tool_face_time_constant_s`` (error naming them
    otherwise); ``tool_face_gain`` / ``tool_face_settle_factor``, when set, override the
    designed values (the margins reported are then those of the overridden loop).
    """
    ctl = case.values["controllers"]
    td, tau = ctl["tool_face_dead_time_s"], ctl["tool_face_time_constant_s"]
    if td is None or tau is None:
        raise DrillsimError(
            "tool-face control needs controllers.tool_face_dead_time_s and controllers."
            "tool_face_time_constant_s (`drillsim step-test CASE --method slide` measures "
            "them)", case.source, "controllers.tool_face_dead_time_s")
    mwd = case.values["mwd"]
    design = design_tool_face(FopdtPlant(td, tau, ctl["tool_face_plant_gain"]),
                              mwd_period_s=mwd["update_period_s"],
                              mwd_latency_s=mwd["latency_s"],
                              phase_margin_deg=ctl["tool_face_phase_margin_deg"])
    gain, factor = ctl["tool_face_gain"], ctl["tool_face_settle_factor"]
    if gain is None and factor is None:
        return design
    return override_design(design, gain=gain, settle_factor=factor)


def override_design(design: ToolFaceDesign, *, gain: float | None = None,
                    settle_factor: float | None = None) -> ToolFaceDesign:
    """``design`` with the law's gain and/or settle factor set by hand, margins recomputed."""
    plant = design.plant
    g = design.gain if gain is None else _check(gain, "tool_face_gain", positive=True)
    factor = (design.settle_factor if settle_factor is None
              else _check(settle_factor, "tool_face_settle_factor"))
    move = move_time_s(90.0 / plant.gain)
    h = decision_period_s(plant, factor, design.mwd_period_s, design.mwd_latency_s, move)
    delay = plant.dead_time_s + design.mwd_latency_s + 0.5 * move
    pm, gm, wc = loop_margins(loop_transfer_function(plant, g, h, delay))
    n = _steps_into_band(plant, g * plant.gain, h, delay, 15.0 / 90.0)
    return replace(design, gain=g, settle_factor=factor, loop_gain=g * plant.gain,
                   decision_period_s=float(h), delay_s=delay, phase_margin_deg=pm, gain_margin=gm,
                   crossover_rad_s=wc, decisions_into_band=n, method="set by hand")
