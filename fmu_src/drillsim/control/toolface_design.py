"""Design of the sampled tool-face controller from a FOPDT model (python-control).

**Plant.** Top-drive angle θ → tool face y, first order plus dead time:
``G(s) = K·e^(−T_d·s)/(τ·s + 1)`` (K: degrees of tool face per degree of top-drive turn once
settled; 1 for an ideal string, below 1 when friction traps part of a move, as the sliding
step test measures).

**Controller** (:class:`drillsim.control.blocks.ToolFaceController`). At decision k it reads the
tool-face error e_k and turns the top drive by ``gain·e_k``: an accumulator
``C(z) = g·z/(z − 1)`` (θ_k = θ_(k−1) + g·e_k; integral action, so no steady-state error to a
set-point step). Two laws:

* **predictor** (default): a Smith predictor. The error is taken from the MWD value plus
  what the model says past moves will still add; the law decides on the first sample taken
  after each move, i.e. every ``j`` MWD periods, ``h = j·P`` with ``j = ceil((L + T_move)/P)``.
  With Ĝ the model, the equivalent controller is
  ``C_eq(z) = g / ((1 − z⁻¹) + g·(K̂·z⁻¹ − Ĝ(z)))``; with a right model the closed loop is
  ``g·G(z)/(1 − (1 − g·K)·z⁻¹)``: the delay-free accumulator loop, delayed.
* **wait** (move and wait): the error is the MWD value; the law waits
  ``W = T_d + settle_factor·τ`` after a move and decides on the first sample taken after
  that, so ``h = T_move + W + P/2 + L`` on average.

The plant seen at the decision instants is the ZOH discretisation of G with the delay
``D = T_d + L + T_move/2`` (the sample a decision uses is L old; a move of duration T_move
acts, on average, at its middle). With ``D = (d + δ)·h``, 0 ≤ δ < 1 and ``a = e^(−h/τ)``
(modified z-transform):

    G(z) = K·(b₁·z + b₂) / (z^(d+1)·(z − a)),   b₁ = 1 − a^(1−δ),   b₂ = a^(1−δ) − a.

**Design** (:func:`design_tool_face`). The loop gain g·K is the largest ≤ 1 (1 = deadbeat)
whose phase margin (``control.stability_margins`` on C·G, or C_eq·G) is at least the target
(default 60°). For the wait law this is done for each settle factor on a grid, and the one
that brings a set-point step into the band (default ±15° of a 90° step) soonest, and keeps
it there, wins (ties: the longer wait). The law's ``gain`` is g = (g·K)/K. For a settled
plant, ``L(z) → g·K/(z − 1)`` and the phase margin is 90° − asin(g·K/2): 60° at deadbeat.
:func:`loop_margins_with_model_error` gives the margins when the true plant differs from
the model the controller was designed with (e.g. the analytical τ).

SI units: seconds, degrees (tool face and angles of a move), rpm only in the move-profile
keywords that mirror ``ToolFaceController``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from drillsim.case import Case
from drillsim.errors import DrillsimError

__all__ = ["LAWS", "FopdtPlant", "ToolFaceDesign", "decision_period_s", "design_from_case",
           "design_tool_face", "frequency_response", "loop_margins",
           "loop_margins_with_model_error", "loop_transfer_function", "move_time_s",
           "override_design", "plant_transfer_function"]

#: Settle factors the design searches (wait = T_d + factor·τ).
SETTLE_FACTORS = tuple(np.round(np.arange(0.0, 6.01, 0.1), 3))
#: Largest loop gain g·K considered: 1 = deadbeat once the plant has settled.
MAX_LOOP_GAIN = 1.0
#: Loop gains g·K the predictor design tries (0.01 steps).
PREDICTOR_LOOP_GAINS = tuple(np.round(np.arange(0.01, MAX_LOOP_GAIN + 1e-9, 0.01), 2))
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


def loop_transfer_function(plant: FopdtPlant, gain: float, period_s: float, delay_s: float,
                           model: FopdtPlant | None = None):
    """Open loop at the decision instants: ``C(z)·G(z)`` with the accumulator
    ``C = gain·z/(z − 1)`` (``model`` None: the wait law), or ``C_eq(z)·G(z)`` of the Smith
    predictor built on ``model`` (module docstring). ``delay_s`` is the plant's whole delay
    T_d + L + T_move/2; the model's is its own T_d plus the same L + T_move/2."""
    import control

    h = period_s
    g_plant = plant_transfer_function(plant, h, delay_s)
    if model is None:
        c = control.tf([gain, 0.0], [1.0, -1.0], dt=h)
    else:
        extra = delay_s - plant.dead_time_s
        g_model = plant_transfer_function(model, h, model.dead_time_s + extra)
        z_inv = control.tf([1.0], [1.0, 0.0], dt=h)
        one = control.tf([1.0], [1.0], dt=h)
        c = control.tf([gain], [1.0], dt=h) / (one - z_inv + gain * (model.gain * z_inv
                                                                      - g_model))
    return control.minreal(c * g_plant, verbose=False)


def frequency_response(loop, n: int = 4000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ω [rad/s], |L|, unwrapped phase [deg]) of a discrete loop on (0, π/dt], log-spaced."""
    h = float(loop.dt)
    w = np.logspace(math.log10(math.pi / h) - 5.0, math.log10(math.pi / h), n)
    val = np.asarray(loop(np.exp(1j * w * h)), dtype=complex).ravel()
    return w, np.abs(val), np.degrees(np.unwrap(np.angle(val)))


def loop_margins(loop) -> tuple[float, float, float]:
    """(phase margin [deg], gain margin [-], gain crossover [rad/s]) of a discrete loop.

    Read off :func:`frequency_response` (python-control evaluates the loop; 4,000 log-spaced
    points up to the Nyquist frequency, linear interpolation between them): the phase margin
    is the smallest angle, over the gain crossovers |L| = 1, from L to −1 along the unit
    circle (180° − |∠L| with ∠L wrapped to (−180°, 180°]), the gain margin 1/|L| at the
    first phase crossover of −180° above ω = 0 (``control.stability_margins`` counts the
    accumulator's pole at z = 1 as a crossover at ω = 0, and its polynomial method loses
    crossovers of the higher-order predictor loops). inf where there is none; a closed loop
    that is unstable gets a phase margin of −inf whatever the crossings say.
    """
    import control

    w, mag, phase = frequency_response(loop)
    pm, wc = math.inf, math.nan
    above = mag >= 1.0
    for i in np.nonzero(above[:-1] != above[1:])[0]:
        f = (mag[i] - 1.0) / (mag[i] - mag[i + 1])
        angle = (phase[i] + f * (phase[i + 1] - phase[i]) + 180.0) % 360.0 - 180.0
        margin = 180.0 - abs(angle)  # angle from the crossing to −1 on the unit circle
        if margin < pm:
            pm, wc = float(margin), float(w[i] + f * (w[i + 1] - w[i]))
    below = np.nonzero(phase <= -180.0 + 1e-6)[0]
    gm = 1.0 / float(mag[below[0]]) if len(below) else math.inf
    if np.max(np.abs(control.feedback(loop).poles())) >= 1.0:
        pm = -math.inf
    return pm, gm, wc


def _steps_into_band(loop, band: float) -> float:
    """Decisions until a unit set-point step stays within ``band`` (inf: never)."""
    import control

    closed = control.feedback(loop)
    resp = control.step_response(closed, T=np.arange(_DECISIONS + 1) * float(loop.dt))
    err = np.abs(1.0 - np.asarray(resp.outputs).ravel())
    outside = np.nonzero(err > band)[0]
    if len(outside) == 0:
        return 0.0
    last = int(outside[-1])
    return math.inf if last >= _DECISIONS - 5 else float(last + 1)


def _gain_for_margin(plant: FopdtPlant, h: float, delay: float, target_deg: float,
                     predictor: bool) -> float:
    """Largest loop gain g·K ≤ MAX_LOOP_GAIN with a phase margin ≥ ``target_deg``.

    Wait law: the phase of C·G does not depend on the gain, so the crossover that gives the
    target margin is where the phase of the unit-gain loop is −180° + target, and the gain
    puts |L| = 1 there. Predictor: C_eq depends on the gain and the margin is not monotonic
    in it; the largest of ``PREDICTOR_LOOP_GAINS`` that meets the target.
    """
    if predictor:  # the margin is not monotonic in the gain: scan a grid, largest first
        for loop_gain in PREDICTOR_LOOP_GAINS[::-1]:
            loop = loop_transfer_function(plant, loop_gain / plant.gain, h, delay, plant)
            if loop_margins(loop)[0] >= target_deg:
                return float(loop_gain)
        return 0.0
    w, mag, phase = frequency_response(loop_transfer_function(plant, 1.0 / plant.gain, h,
                                                              delay))
    at = np.nonzero(phase <= -180.0 + target_deg)[0]
    if len(at) == 0:  # the phase never gets there: any gain meets the margin
        return MAX_LOOP_GAIN
    i = int(at[0])
    if i == 0:
        return 0.0
    f = (phase[i - 1] - (-180.0 + target_deg)) / (phase[i - 1] - phase[i])
    m = mag[i - 1] + f * (mag[i] - mag[i - 1])
    return min(MAX_LOOP_GAIN, 1.0 / m)


@dataclass(frozen=True)
class ToolFaceDesign:
    """A designed tool-face controller and its margins (SI: s, deg)."""

    plant: FopdtPlant  #: the model the controller is designed with
    predictor: bool  #: Smith predictor (True) or move and wait (False)
    gain: float  #: law gain g: fraction of the tool-face error turned per move
    settle_factor: float  #: wait = T_d + settle_factor·τ after a move (wait law)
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
    method: str = "designed"
    #: shaped orienting move of the predictor law (ToolFaceController): overdrive A (1: off)
    orient_overdrive: float = 1.0
    #: ... and the tool-face error above which it shapes [deg]
    orient_threshold_deg: float = 30.0
    #: reactive-torque feedforward of the predictor: tool face per Pa of motor ΔP once
    #: settled, K_r [deg/Pa] (0: off; :func:`drillsim.control.tuning.reactive_gain_deg_per_pa`)
    reactive_gain_deg_per_pa: float = 0.0

    @property
    def wait_s(self) -> float:
        if self.predictor:
            return 0.0
        return self.plant.dead_time_s + self.settle_factor * self.plant.time_constant_s

    @property
    def time_into_band_s(self) -> float:
        """Predicted time for a set-point step to enter the band and stay [s]."""
        return self.decisions_into_band * self.decision_period_s

    def loop(self, true_plant: FopdtPlant | None = None):
        """The open loop at the decision instants (``control.TransferFunction``), on the
        model or on ``true_plant`` (the controller still built on the model)."""
        plant = self.plant if true_plant is None else true_plant
        delay = self.delay_s - self.plant.dead_time_s + plant.dead_time_s
        return loop_transfer_function(plant, self.gain, self.decision_period_s, delay,
                                      self.plant if self.predictor else None)

    def controller_kwargs(self) -> dict[str, Any]:
        """Keywords of :class:`drillsim.control.blocks.ToolFaceController` for this design."""
        return {"dead_time_s": self.plant.dead_time_s,
                "time_constant_s": self.plant.time_constant_s,
                "gain": self.gain, "settle_factor": self.settle_factor,
                "mwd_latency_s": self.mwd_latency_s, "predictor": self.predictor,
                "plant_gain": self.plant.gain, "orient_overdrive": self.orient_overdrive,
                "orient_threshold_deg": self.orient_threshold_deg,
                "reactive_gain_deg_per_pa": self.reactive_gain_deg_per_pa}

    def summary(self) -> dict[str, Any]:
        return {"law": "predictor" if self.predictor else "wait",
                "plant_gain": self.plant.gain, "dead_time_s": self.plant.dead_time_s,
                "time_constant_s": self.plant.time_constant_s, "gain": self.gain,
                "settle_factor": self.settle_factor, "wait_s": self.wait_s,
                "decision_period_s": self.decision_period_s,
                "phase_margin_deg": self.phase_margin_deg, "gain_margin": self.gain_margin,
                "predicted_time_into_band_s": self.time_into_band_s, "method": self.method}


LAWS = ("predictor", "wait")


def _timing(plant: FopdtPlant, predictor: bool, factor: float, period: float, latency: float,
            move: float) -> tuple[float, float]:
    """(decision period h, delay D) of a law (module docstring)."""
    delay = plant.dead_time_s + latency + 0.5 * move
    if predictor:
        return period * max(1, math.ceil((latency + move) / period - 1e-9)), delay
    return decision_period_s(plant, factor, period, latency, move), delay


def _finish(plant: FopdtPlant, predictor: bool, gain: float, factor: float, h: float,
            delay: float, target: float, period: float, latency: float, band: float,
            method: str) -> ToolFaceDesign:
    loop = loop_transfer_function(plant, gain, h, delay, plant if predictor else None)
    pm, gm, wc = loop_margins(loop)
    return ToolFaceDesign(plant=plant, predictor=predictor, gain=float(gain),
                          settle_factor=float(factor), loop_gain=float(gain * plant.gain),
                          decision_period_s=float(h), delay_s=float(delay),
                          phase_margin_deg=pm, gain_margin=gm, crossover_rad_s=wc,
                          target_phase_margin_deg=target,
                          decisions_into_band=_steps_into_band(loop, band),
                          mwd_period_s=period, mwd_latency_s=latency, method=method)


def design_tool_face(plant: FopdtPlant, *, mwd_period_s: float, mwd_latency_s: float,
                     phase_margin_deg: float = 60.0, law: str = "predictor",
                     band_fraction: float = 15.0 / 90.0, typical_move_deg: float = 90.0,
                     max_speed_rpm: float = 10.0, acceleration_rpm_per_s: float = 10.0,
                     settle_factors: tuple[float, ...] = SETTLE_FACTORS) -> ToolFaceDesign:
    """Gain (and, for the wait law, the wait) of the tool-face law for ``plant``.

    ``law``: "predictor" or "wait" (module docstring); ``phase_margin_deg`` in (0, 90);
    ``band_fraction``: the band as a fraction of the step (15/90: ±15° after a 90° set-point
    change); ``typical_move_deg``: the tool-face change whose top-drive move duration enters
    the decision period and the delay.
    """
    p = _check(mwd_period_s, "mwd_period_s", positive=True)
    lat = _check(mwd_latency_s, "mwd_latency_s")
    target = float(phase_margin_deg)
    if not 0.0 < target < 90.0:
        raise DrillsimError(f"must be in (0, 90) deg, got {phase_margin_deg!r}",
                            where="phase_margin_deg")
    if law not in LAWS:
        raise DrillsimError(f"unknown law {law!r}; use one of {', '.join(LAWS)}", where="law")
    predictor = law == "predictor"
    band = _check(band_fraction, "band_fraction", positive=True)
    move = move_time_s(typical_move_deg / plant.gain, max_speed_rpm, acceleration_rpm_per_s)
    best: tuple[float, float, float, float, float] | None = None
    for factor in ((0.0,) if predictor else settle_factors):
        h, delay = _timing(plant, predictor, factor, p, lat, move)
        loop_gain = _gain_for_margin(plant, h, delay, target, predictor)
        if loop_gain <= 0.0:
            continue
        n = _steps_into_band(loop_transfer_function(plant, loop_gain / plant.gain, h, delay,
                                                    plant if predictor else None), band)
        if best is None or n * h <= best[0] * (1.0 + 1e-9):
            best = (n * h, float(factor), loop_gain, h, delay)
    if best is None or not math.isfinite(best[0]):
        raise DrillsimError(f"no {law} design reaches a {target} deg phase margin",
                            where="phase_margin_deg")
    _, factor, loop_gain, h, delay = best
    method = ("Smith predictor, accumulator" if predictor else "move and wait, accumulator")
    return _finish(plant, predictor, loop_gain / plant.gain, factor, h, delay, target, p, lat,
                   band, f"{method} on the ZOH FOPDT model, {target:g} deg phase margin")


def loop_margins_with_model_error(design: ToolFaceDesign, true_plant: FopdtPlant
                                  ) -> tuple[float, float]:
    """(phase margin [deg], gain margin [-]) of ``design`` on ``true_plant``; −inf: the
    closed loop is unstable."""
    pm, gm, _ = loop_margins(design.loop(true_plant))
    return pm, gm


def design_from_case(case: Case) -> ToolFaceDesign:
    """The design for a case's ``[controllers]`` tool-face keys and ``[mwd]`` timing.

    Needs ``tool_face_dead_time_s`` and ``tool_face_time_constant_s`` (error naming them
    otherwise); ``tool_face_gain`` / ``tool_face_settle_factor``, when set, override the
    designed values (the margins reported are then those of the overridden loop);
    ``tool_face_orient_overdrive`` / ``tool_face_orient_threshold_deg`` are carried to the
    controller (its shaped orienting move; they do not change the design's margins).
    """
    ctl = case.values["controllers"]
    td, tau = ctl["tool_face_dead_time_s"], ctl["tool_face_time_constant_s"]
    if td is None or tau is None:
        raise DrillsimError(
            "tool-face control needs controllers.tool_face_dead_time_s and controllers."
            "tool_face_time_constant_s (`drillsim step-test CASE --method slide` measures "
            "them)", case.source, "controllers.tool_face_dead_time_s")
    if ctl["tool_face_law"] not in LAWS:
        raise DrillsimError(f"unknown law {ctl['tool_face_law']!r}; use one of "
                            f"{', '.join(LAWS)}", case.source, "controllers.tool_face_law")
    mwd = case.values["mwd"]
    design = design_tool_face(FopdtPlant(td, tau, ctl["tool_face_plant_gain"]),
                              mwd_period_s=mwd["update_period_s"],
                              mwd_latency_s=mwd["latency_s"],
                              phase_margin_deg=ctl["tool_face_phase_margin_deg"],
                              law=ctl["tool_face_law"])
    gain, factor = ctl["tool_face_gain"], ctl["tool_face_settle_factor"]
    if gain is not None or factor is not None:
        design = override_design(design, gain=gain, settle_factor=factor)
    return replace(design, orient_overdrive=float(ctl["tool_face_orient_overdrive"]),
                   orient_threshold_deg=float(ctl["tool_face_orient_threshold_deg"]))


def override_design(design: ToolFaceDesign, *, gain: float | None = None,
                    settle_factor: float | None = None) -> ToolFaceDesign:
    """``design`` with the law's gain and/or settle factor set by hand, margins recomputed."""
    plant = design.plant
    g = design.gain if gain is None else _check(gain, "tool_face_gain", positive=True)
    factor = (design.settle_factor if settle_factor is None
              else _check(settle_factor, "tool_face_settle_factor"))
    move = move_time_s(90.0 / plant.gain)
    h, delay = _timing(plant, design.predictor, factor, design.mwd_period_s,
                       design.mwd_latency_s, move)
    done = _finish(plant, design.predictor, g, factor, h, delay,
                   design.target_phase_margin_deg, design.mwd_period_s, design.mwd_latency_s,
                   15.0 / 90.0, "set by hand")
    return replace(done, orient_overdrive=design.orient_overdrive,
                   orient_threshold_deg=design.orient_threshold_deg)
