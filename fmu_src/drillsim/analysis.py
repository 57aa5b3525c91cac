"""Dead time T_d and time constant τ of the torsional response (README, Model): identification
from a (simulated or measured) response, the analytical SCADA estimate, and an FOPDT fit.

Two experiments, both in closed loop with the case's tuned top-drive PI (the hoist PI holds
the block still; with ``wob_lbf`` the hook is slacked off by that much instead):

* **speed step** (``method="speed"``): top-drive set point 0 → N rpm at ``start_s``; the
  response is the speed of the motor housing (the bottom string node, over ground).
* **positional move** (``method="position"``, the thesis's): top drive 0 → N rpm → 0, held
  long enough to turn it by ``move_deg``; the response is the housing angle.

Thresholds (the exact rules, also in ``docs/analysis.md``), with f = ``START_FRACTION`` = 2 %:

1. *The top drive starts to turn* at ``t_start``: the first time *after the set-point change*
   that its speed departs from its mean over the ``window_s`` before the change by more than
   f·N (2 % of the commanded step; 1.2 rpm for 60 rpm), interpolated between samples. Wiggles
   while the motor starts up, before the change, cannot trigger it. The dead time is reported
   from this instant (``dead_time_s``) and from the set-point change itself
   (``setpoint_dead_time_s``, what a controller that sends the set point sees).
2. *Initial value* y₀: the mean of the response over the last ``window_s`` before
   ``t_start`` only (a start-up transient earlier in the record must not bias it);
   ``initial_settled`` reports whether its standard deviation there is below 2 % of the change.
   *Final value* y_f: the mean over the last ``window_s`` of the record. The position run
   is extended (up to ``max_hold_s`` after the move) until the housing is *still*: its angle
   spans less than 0.5 % of its change (or 0.5°) over that window — friction then holds the
   trapped twist and y_f is where the housing stopped. The speed run rotates for
   ``rotate_s`` and y_f is the mean housing speed over the window (at steady rotation the
   housing turns, on average, at the top drive's speed; torsional oscillations average out).
   ``settled`` reports whether the response's standard deviation over the window is below
   2 % of its change.
3. *The response starts to move* at ``t_onset``: the last upward crossing, before ``t_63``,
   of y₀ + f·(y_f − y₀) (the last, so noise before the move cannot trigger it).
4. ``t_63``: the first time the response reaches y₀ + (1 − 1/e)·(y_f − y₀).
5. Raw values: ``raw_dead_time_s = t_onset − t_start``, ``raw_time_constant_s = t_63 −
   t_onset`` (the thesis's wording read literally). Reported values are the first-order-plus-
   dead-time (FOPDT) model through the same two points — a first-order response needs
   τ·ln(1/(1 − f)) = 0.0202 τ to rise by f after its dead time, so
   ``time_constant_s = (t_63 − t_onset)/(1 − ln(1/(1 − f)))`` and
   ``dead_time_s = t_63 − t_start − time_constant_s`` (clipped at 0). This recovers T_d and τ
   of an exact FOPDT response, where the raw values are off by 2 % of τ.

A test is *invalid* (T_d and τ NaN, ``valid`` False, the reason in ``invalid_reason``) when
the bit was asked to be on bottom (``wob_lbf``) but left it, when the mud motor stalled (rotor
speed below 5 % of its no-load speed) after the set-point change, or when the response had not
settled before the change.

The analytical estimate (thesis Eq. 57): τ_a = (SDT/ω_TD)·L/(G·J_pipe), SDT = surface torque
− motor torque, both the mean over the last ``window_s`` of the speed run (rotating steadily
at ω_TD, their mean speed over the same window), L the bit depth (string length), J the drill
pipe's polar moment only (the first ``drill_pipe`` component). The FOPDT fit
(:func:`fit_fopdt`) simulates K·e^(−T_d s)/(τs + 1) with python-control (``control.tf`` +
``forced_response``, the delay exact, as a shift of the input) from the *measured* top-drive
signal (speed, or angle for the position move) and fits K, T_d, τ by least squares; its error
is the RMS residual over |y_f − y₀|.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import engine as kn
from .case import Case, load_case
from .drillstring import PIPE_TYPES
from .errors import DrillsimError
from .units import DEG, FT, FTLBF, GPM, LBF, PSI, RPM

START_FRACTION = 0.02  #: "starts to move": 2 % of the final change
RISE_FRACTION = 1.0 - math.exp(-1.0)  #: the 63.2 % point
ONSET_LAG = -math.log(1.0 - START_FRACTION)  #: a first-order lag needs 0.0202 τ to rise by f
METHODS = ("position", "speed")

__all__ = [
    "FopdtFit", "Identification", "StepRecord", "StepTestResult", "METHODS", "ONSET_LAG",
    "RISE_FRACTION", "START_FRACTION", "analytical_time_constant", "first_crossing",
    "fit_fopdt", "foh_coefficients", "fopdt_response", "identify_response",
    "STALL_FRACTION", "pipe_polar_moment", "plot_step_test", "record_step", "record_validity",
    "step_test", "turn_on_time",
]


# =========================================================================== identification


@dataclass(frozen=True)
class Identification:
    """T_d and τ of one response (s), the points they come from and the levels used."""

    dead_time_s: float
    time_constant_s: float
    start_time_s: float
    onset_time_s: float
    rise_time_s: float
    initial: float
    final: float
    change: float
    settled: bool
    raw_dead_time_s: float
    raw_time_constant_s: float
    moved: bool = True
    initial_settled: bool = True

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _interp_crossing(t: np.ndarray, z: np.ndarray, i: int, level: float) -> float:
    """Time where z crosses ``level`` between samples i − 1 and i (linear)."""
    if i <= 0:
        return float(t[0])
    z0, z1 = z[i - 1], z[i]
    if z1 == z0:
        return float(t[i])
    frac = (level - z0) / (z1 - z0)
    return float(t[i - 1] + min(max(frac, 0.0), 1.0) * (t[i] - t[i - 1]))


def first_crossing(t: np.ndarray, z: np.ndarray, level: float, after: float = -math.inf
                   ) -> float:
    """First time (interpolated) at or after ``after`` where z ≥ level; NaN if never."""
    idx = np.nonzero((z >= level) & (t >= after))[0]
    if idx.size == 0:
        return math.nan
    return _interp_crossing(t, z, int(idx[0]), level)


def turn_on_time(t: np.ndarray, speed: np.ndarray, commanded: float,
                 fraction: float = START_FRACTION, *, after: float = -math.inf,
                 baseline_window_s: float = 0.0) -> float:
    """When the top drive starts to turn: the first time at or after ``after`` (the set-point
    change) that |speed − baseline| > fraction·|commanded|; the baseline is the mean speed over
    the ``baseline_window_s`` before ``after`` (0 when no window or nothing before it)."""
    if commanded == 0:
        raise DrillsimError("the commanded speed step must not be 0", where="rpm")
    t = np.asarray(t, dtype=float)
    speed = np.asarray(speed, dtype=float)
    base = 0.0
    if baseline_window_s > 0 and math.isfinite(after):
        pre = (t < after) & (t >= after - baseline_window_s)
        if np.any(pre):
            base = float(np.mean(speed[pre]))
    return first_crossing(t, np.abs(speed - base) / abs(commanded), fraction, after=after)


def identify_response(t: np.ndarray, y: np.ndarray, start_time_s: float, *,
                      window_s: float = 5.0, final: float | None = None,
                      min_change: float = 0.0, start_fraction: float = START_FRACTION,
                      settle_tolerance: float = 0.02, initial_window_s: float | None = None
                      ) -> Identification:
    """T_d and τ of response ``y(t)`` to an input that starts at ``start_time_s``.

    See the module docstring for the thresholds. ``final`` overrides the final value (else
    the mean over the last ``window_s``). The initial value is the mean over the
    ``initial_window_s`` (default ``window_s``) before ``start_time_s`` only. When |change| ≤
    ``min_change`` the response did not move: T_d and τ are NaN and ``moved`` is False.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 3:
        raise DrillsimError("time and response must be 1-D arrays of the same length (>= 3)",
                            where="identify_response")
    if not np.all(np.isfinite(y)) or not np.all(np.diff(t) > 0):
        raise DrillsimError("response must be finite and time strictly increasing",
                            where="identify_response")
    if not (t[0] <= start_time_s < t[-1]):
        raise DrillsimError(f"start time {start_time_s} outside the record "
                            f"[{t[0]}, {t[-1]}]", where="identify_response")
    pre_s = window_s if initial_window_s is None else initial_window_s
    before = (t <= start_time_s) & (t >= start_time_s - pre_s)
    y0 = float(np.mean(y[before])) if np.any(before) else float(y[0])
    tail = t >= t[-1] - window_s
    yf = float(np.mean(y[tail])) if final is None else float(final)
    change = yf - y0
    nan = math.nan
    if not abs(change) > min_change:
        return Identification(nan, nan, start_time_s, nan, nan, y0, yf, change, True, nan, nan,
                              moved=False)
    z = (y - y0) / change
    settled = bool(np.std(z[tail]) <= settle_tolerance)
    initial_settled = bool(np.std(z[before]) <= settle_tolerance) if np.any(before) else True
    t63 = first_crossing(t, z, RISE_FRACTION, after=start_time_s)
    if math.isnan(t63):
        return Identification(nan, nan, start_time_s, nan, nan, y0, yf, change, settled, nan,
                              nan, moved=False, initial_settled=initial_settled)
    # last upward crossing of the onset level in [start, t63]
    i63 = int(np.searchsorted(t, t63))
    seg = slice(int(np.searchsorted(t, start_time_s)), i63 + 1)
    zs, ts = z[seg], t[seg]
    below = np.nonzero(zs < start_fraction)[0]
    if below.size == 0:
        onset = float(start_time_s)
    else:
        j = int(below[-1]) + 1
        onset = _interp_crossing(ts, zs, j, start_fraction) if j < zs.size else float(ts[-1])
    raw_td = onset - start_time_s
    raw_tau = t63 - onset
    lag = -math.log(1.0 - start_fraction)
    tau = raw_tau / (1.0 - lag)
    td = max(0.0, t63 - start_time_s - tau)
    return Identification(td, tau, float(start_time_s), onset, t63, y0, yf, change, settled,
                          raw_td, raw_tau, initial_settled=initial_settled)


# =========================================================================== FOPDT


@dataclass(frozen=True)
class FopdtFit:
    """K·e^(−T_d s)/(τ s + 1) fitted from input to output; ``nrmse`` = RMS residual/|change|."""

    gain: float
    dead_time_s: float
    time_constant_s: float
    rms_error: float
    nrmse: float
    success: bool

    def transfer_function(self):
        """The fitted lag K/(τs + 1) as a python-control ``TransferFunction`` (delay apart)."""
        import control

        return control.tf([self.gain], [self.time_constant_s, 1.0])

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def foh_coefficients(gain: float, time_constant_s: float, step_s: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of K/(τs + 1) for an input linear between samples (first-order
    hold): y[k+1] = a·y[k] + K·(c·u[k+1] + (1 − a − c)·u[k]), a = e^(−h/τ),
    c = 1 − (τ/h)(1 − a). Equal to ``control.sample_system(tf, h, method="foh")``."""
    tau = max(time_constant_s, 1e-9)
    a = math.exp(-step_s / tau)
    c = 1.0 - tau / step_s * (1.0 - a) if step_s / tau > 1e-8 else 0.5 * step_s / tau
    return np.array([gain * c, gain * (1.0 - a - c)]), np.array([1.0, -a])


def fopdt_response(t: np.ndarray, u: np.ndarray, gain: float, dead_time_s: float,
                   time_constant_s: float) -> np.ndarray:
    """Output of K·e^(−T_d s)/(τs + 1) for input u(t) (deviations from rest at t[0]).

    The dead time is exact: the input is shifted by T_d (linear interpolation, held at u[0]
    before t[0]). On a uniform time grid the lag runs as its exact first-order-hold recursion
    (:func:`foh_coefficients`, a recursive filter: fast enough for least squares); otherwise
    python-control simulates it (``control.tf`` + ``control.forced_response``).
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    shifted = np.interp(t - dead_time_s, t, u, left=u[0]) - u[0]
    steps = np.diff(t)
    if t.size > 2 and np.ptp(steps) <= 1e-9 * max(float(steps[0]), 1e-300):
        from scipy.signal import lfilter

        b, a = foh_coefficients(gain, time_constant_s, float(steps[0]))
        return lfilter(b, a, shifted)
    import control

    sys = control.tf([gain], [max(time_constant_s, 1e-9), 1.0])
    resp = control.forced_response(sys, T=t, U=shifted)
    return np.asarray(resp.outputs, dtype=float).ravel()


def fit_fopdt(t: np.ndarray, u: np.ndarray, y: np.ndarray, start_time_s: float,
              guess: tuple[float, float, float] | None = None, lead_s: float = 0.5,
              max_points: int = 3000) -> FopdtFit:
    """Least-squares FOPDT from input u to output y over [start − lead_s, end].

    ``guess`` = (K, T_d, τ); by default from :func:`identify_response` and the input's change.
    Deviations are taken from the values at the start of the window. Long records are
    resampled to at most ``max_points`` uniform points (the fit's cost).
    """
    from scipy.optimize import least_squares

    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    keep = t >= start_time_s - lead_s
    t, u, y = t[keep], u[keep], y[keep]
    n_grid = min(max_points, t.size)
    grid = np.linspace(t[0], t[-1], n_grid)  # uniform: the fast exact discretisation
    u, y, t = np.interp(grid, t, u), np.interp(grid, t, y), grid
    u = u - u[0]
    y = y - y[0]
    du = float(np.mean(u[-max(3, u.size // 20):]))
    dy = float(np.mean(y[-max(3, y.size // 20):]))
    if du == 0 or dy == 0:
        nan = math.nan
        return FopdtFit(nan, nan, nan, nan, nan, False)
    if guess is None:
        ident = identify_response(t, y, start_time_s, window_s=(t[-1] - t[0]) / 20)
        td0 = ident.dead_time_s if math.isfinite(ident.dead_time_s) else 0.0
        tau0 = ident.time_constant_s if math.isfinite(ident.time_constant_s) else 1.0
        guess = (dy / du, td0, tau0)
    k0, td0, tau0 = guess
    span = float(t[-1] - t[0])

    def residual(p: np.ndarray) -> np.ndarray:
        k, td, log_tau = p
        return fopdt_response(t, u, k, td, math.exp(log_tau)) - y

    x0 = np.array([k0, min(max(td0, 0.0), span), math.log(max(tau0, 1e-3))])
    lo = np.array([-np.inf, 0.0, math.log(1e-3)])
    hi = np.array([np.inf, span, math.log(1e4)])
    x0 = np.clip(x0, lo + 1e-12, hi - 1e-12)
    best = None
    for td_try in (x0[1], 0.5 * x0[1], min(span, 1.5 * x0[1] + 0.05)):
        start = x0.copy()
        start[1] = td_try
        sol = least_squares(residual, start, bounds=(lo, hi), x_scale=[abs(k0) or 1.0, 1.0, 1.0],
                            diff_step=1e-4, max_nfev=200)
        if best is None or sol.cost < best.cost:
            best = sol
    k, td, log_tau = best.x
    rms = float(np.sqrt(np.mean(best.fun**2)))
    return FopdtFit(float(k), float(td), float(math.exp(log_tau)), rms, rms / abs(dy),
                    bool(best.success))


# =========================================================================== analytical


def pipe_polar_moment(case_or_model) -> float:
    """J [m⁴] of the drill pipe (the first ``drill_pipe`` component), for README, Model's τ."""
    from .model import Model, build_model

    model = case_or_model if isinstance(case_or_model, Model) else build_model(case_or_model)
    for comp in model.mesh.components:
        if comp.kind in PIPE_TYPES and comp.length_m > 0:
            return comp.polar_moment_m4
    raise DrillsimError("the string has no drill_pipe: the analytical time constant uses the "
                        "drill pipe's J", model.case.source, "string.components")


def analytical_time_constant(sdt_nm: float, omega_rad_s: float, length_m: float,
                             shear_modulus_pa: float, polar_m4: float) -> float:
    """τ = (SDT/ω_TD)·L/(G·J) [s] (thesis Eq. 57; SI: c/k)."""
    if omega_rad_s == 0:
        raise DrillsimError("the top drive must rotate for the string delta torque",
                            where="omega")
    return sdt_nm / omega_rad_s * length_m / (shear_modulus_pa * polar_m4)


# =========================================================================== simulation


@dataclass
class StepRecord:
    """Signals of one step experiment, SI, sampled every control interval."""

    method: str
    rpm: float
    time_s: np.ndarray
    setpoint_rad_s: np.ndarray
    top_drive_speed_rad_s: np.ndarray
    top_drive_angle_rad: np.ndarray
    housing_angle_rad: np.ndarray
    housing_speed_rad_s: np.ndarray
    surface_torque_nm: np.ndarray
    motor_torque_nm: np.ndarray
    wob_n: np.ndarray
    step_time_s: float
    move_end_s: float = math.nan
    wall_s: float = 0.0
    steps: int = 0
    #: rotor speed relative to the housing [rad/s] and bit-on-bottom flag (1/0) per sample
    motor_speed_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: the motor's no-load speed at the test's flow [rad/s] (0: no motor or no flow)
    motor_no_load_rad_s: float = 0.0


def record_step(case: Case, method: str = "speed", rpm: float = 60.0, *, start_s: float = 1.0,
                move_deg: float = 360.0, rotate_s: float = 30.0, hold_s: float = 20.0,
                max_hold_s: float = 120.0, window_s: float = 5.0, flow_gpm: float = 0.0,
                wob_lbf: float | None = None, plant: Any = None,
                wob_control_s: float | None = None) -> StepRecord:
    """Simulate one experiment (see the module docstring); returns the recorded signals.

    speed: the set point steps to ``rpm`` at ``start_s`` and holds for ``rotate_s``.
    position: it steps to ``rpm`` at ``start_s`` and back to 0 after move_deg/(6·rpm) s; the
    record then runs ``hold_s`` and is extended by ``window_s`` at a time (to ``max_hold_s``)
    until the housing is still. ``wob_lbf``: slack off the hook by that much (constant hook
    load = static hook load − WOB) instead of holding the block; needs the bit on bottom.
    ``wob_control_s``: hold ``wob_lbf`` with an auto-driller in WOB mode instead of a fixed
    hook load: the block-speed set point of the case's hoist PI integrates the WOB error,
    dv_set/dt = (WOB_target − WOB)/(B·T_w), B the bit's dWOB/dROP at the motor's no-load speed
    (``slide_test.bit_damper_n_s_per_m``), T_w = ``wob_control_s`` (the loop's time constant on
    bottom). Needs the bit on bottom and a motor with flow.
    ``plant``: a callable ``plant(case)`` giving the simulation to test instead of the FE
    ``Simulation`` (duck-typed: ``step``, ``outputs``, ``ut``/``vt``, ``sc``,
    ``static_hook_load_n``, e.g. ``drillsim.lumped.LumpedSimulation``); same controllers.
    """
    from .runner import ClosedLoop

    if method not in METHODS:
        raise DrillsimError(f"unknown method {method!r}; use one of {', '.join(METHODS)}",
                            where="method")
    if not (math.isfinite(rpm) and rpm != 0):
        raise DrillsimError(f"must be finite and non-zero, got {rpm}", where="rpm")
    if method == "position" and not (math.isfinite(move_deg) and move_deg > 0):
        raise DrillsimError(f"must be > 0, got {move_deg}", where="move_deg")
    loop = ClosedLoop(case)
    sim = loop.sim if plant is None else plant(case)
    h = loop.control_dt
    omega = rpm * RPM
    flow = flow_gpm * GPM
    hook_fixed = None
    if wob_lbf is not None:
        if sim.sc[kn.S_CONTACT] < 0.5:
            raise DrillsimError("wob_lbf needs the bit on bottom (well.hole_depth_ft = "
                                "string.bit_depth_ft, or leave hole depth unset)",
                                case.source, "well.hole_depth_ft")
        hook_fixed = sim.static_hook_load_n - wob_lbf * LBF
    wob_gain = 0.0  # auto-driller: d(v_set)/dt per N of WOB error [m/s² per N]
    if wob_lbf is not None and wob_control_s is not None:
        from .slide_test import bit_damper_n_s_per_m

        wob_gain = 1.0 / (bit_damper_n_s_per_m(loop, flow) * wob_control_s)
        hook_fixed = None
        loop.hoist.preset_output(sim.static_hook_load_n - wob_lbf * LBF)
    v_set = 0.0
    motor = loop.sim.model.motor
    no_load = motor.speed_per_flow * flow if (motor is not None and flow > 0) else 0.0
    move_end = start_s + move_deg / (6.0 * abs(rpm)) if method == "position" else math.inf
    end = start_s + (rotate_s if method == "speed" else move_end - start_s + hold_s)
    hard_end = end if method == "speed" else move_end + max_hold_s
    cols: dict[str, list[float]] = {k: [] for k in (
        "t", "sp", "w", "a", "ha", "hs", "st", "mt", "wob", "ms", "ct")}

    def sample(tt: float, sp: float, out: dict[str, float]) -> None:
        cols["t"].append(tt)
        cols["sp"].append(sp)
        cols["w"].append(out["top_drive_speed"])
        cols["a"].append(out["top_drive_angle"])
        cols["ha"].append(float(sim.ut[-1]))
        cols["hs"].append(float(sim.vt[-1]))
        cols["st"].append(out["surface_torque"])
        cols["mt"].append(float(sim.sc[kn.S_MOTOR_TORQUE]) if flow > 0 else 0.0)
        cols["wob"].append(out["wob"])
        cols["ms"].append(float(sim.sc[kn.S_MOTOR_SPEED]) if flow > 0 else 0.0)
        cols["ct"].append(float(sim.sc[kn.S_CONTACT]))

    out = sim.outputs()
    sample(0.0, 0.0, out)
    began = time.perf_counter()
    k = 0
    while True:
        t = k * h
        if t >= end - 1e-9:
            if method == "speed" or t >= hard_end - 1e-9 or _still(cols, window_s):
                break
            end = min(hard_end, end + window_s)
        sp = omega if start_s - 1e-9 <= t < move_end - 1e-9 else 0.0
        if hook_fixed is None:
            if wob_gain > 0:
                v_set += h * wob_gain * (wob_lbf * LBF - out["wob"])
            hook = loop.hoist.step(v_set, out["block_velocity"], h)
        else:
            hook = hook_fixed
        torque = loop.top_drive.step(sp, out["top_drive_speed"], h)
        out = sim.step(hook, torque, flow, h)
        k += 1
        sample(k * h, sp, out)
    wall = time.perf_counter() - began
    arr = {key: np.asarray(v) for key, v in cols.items()}
    return StepRecord(method=method, rpm=rpm, time_s=arr["t"], setpoint_rad_s=arr["sp"],
                      top_drive_speed_rad_s=arr["w"], top_drive_angle_rad=arr["a"],
                      housing_angle_rad=arr["ha"], housing_speed_rad_s=arr["hs"],
                      surface_torque_nm=arr["st"], motor_torque_nm=arr["mt"], wob_n=arr["wob"],
                      step_time_s=start_s, move_end_s=move_end, wall_s=wall, steps=k,
                      motor_speed_rad_s=arr["ms"], contact=arr["ct"],
                      motor_no_load_rad_s=no_load)


def _still(cols: dict[str, list[float]], window_s: float) -> bool:
    """Housing still over the last window: its angle spans < max(0.5 % of its change, 0.5°)."""
    t = np.asarray(cols["t"])
    ha = np.asarray(cols["ha"])
    tail = t >= t[-1] - window_s
    change = abs(ha[-1] - ha[0])
    span = float(np.ptp(ha[tail]))
    return span <= max(0.005 * change, 0.5 * DEG)


STALL_FRACTION = 0.05  #: a motor below 5 % of its no-load speed counts as stalled


def record_validity(rec: StepRecord, from_s: float, on_bottom: bool,
                    wob_target_n: float | None = None,
                    torque_limit_nm: float | None = None) -> str:
    """Why a record cannot give T_d and τ after ``from_s`` ('' when it can): the bit left the
    bottom though ``on_bottom`` was asked for, the WOB before ``from_s`` (mean over the 5 s
    before it) was under half of ``wob_target_n`` (the string cannot deliver the weight), the
    top drive hit ``torque_limit_nm`` (2 % margin), or the mud motor stalled."""
    after = rec.time_s >= from_s
    pre = (rec.time_s < from_s) & (rec.time_s >= from_s - 5.0)
    if wob_target_n is not None and np.any(pre):
        wob0 = float(np.mean(rec.wob_n[pre]))
        if wob0 < 0.5 * wob_target_n:
            return (f"WOB {wob0 / LBF:,.0f} lbf before the set point, under half the target "
                    f"{wob_target_n / LBF:,.0f} lbf: the sliding string does not deliver the "
                    "weight (axial drag)")
    if torque_limit_nm is not None and np.any(
            np.abs(rec.surface_torque_nm[after]) >= 0.98 * torque_limit_nm):
        return (f"the top drive reached its torque limit ({torque_limit_nm / FTLBF:,.0f} "
                "ft·lbf)")
    if on_bottom and rec.contact.size and np.any(rec.contact[after] < 0.5):
        t_off = float(rec.time_s[after][np.argmax(rec.contact[after] < 0.5)])
        return f"the bit left the bottom at t = {t_off:.1f} s (an off-bottom test)"
    if rec.motor_no_load_rad_s > 0 and rec.motor_speed_rad_s.size:
        slow = rec.motor_speed_rad_s[after] < STALL_FRACTION * rec.motor_no_load_rad_s
        if np.any(slow):
            t_stall = float(rec.time_s[after][np.argmax(slow)])
            wob = float(np.max(rec.wob_n[after])) / LBF
            return (f"the mud motor stalled at t = {t_stall:.1f} s (WOB up to {wob:,.0f} lbf): "
                    "the test measured a stalled motor")
    return ""


# =========================================================================== step test


@dataclass
class StepTestResult:
    """Outcome of :func:`step_test`: T_d, τ, the analytical τ, the fit and the records."""

    method: str
    rpm: float
    dead_time_s: float
    time_constant_s: float
    analytical_time_constant_s: float
    identification: Identification
    fit: FopdtFit | None
    speed_identification: Identification
    string_delta_torque_nm: float
    omega_rad_s: float
    length_m: float
    pipe_polar_m4: float
    shear_modulus_pa: float
    steady_twist_rad: float
    move_deg: float
    top_drive_move_deg: float
    housing_move_deg: float
    wob_n: float
    nodes: int
    wall_s: float
    simulated_s: float
    case_source: str
    speed_record: StepRecord
    position_record: StepRecord | None = None
    notes: list[str] = field(default_factory=list)
    valid: bool = True
    invalid_reason: str = ""
    #: T_d timed from the set-point change rather than from top-drive motion [s]
    setpoint_dead_time_s: float = math.nan

    @property
    def record(self) -> StepRecord:
        """The record the reported T_d and τ come from."""
        return self.position_record if self.method == "position" else self.speed_record

    def summary(self) -> dict[str, Any]:
        """JSON-friendly result (s, ft, ft·lbf, deg, rpm)."""
        fit = self.fit
        return {
            "dead_time_s": self.dead_time_s,
            "time_constant_s": self.time_constant_s,
            "analytical_time_constant_s": self.analytical_time_constant_s,
            "method": self.method,
            "valid": self.valid,
            "invalid_reason": self.invalid_reason,
            "setpoint_dead_time_s": self.setpoint_dead_time_s,
            "rpm": self.rpm,
            "raw_dead_time_s": self.identification.raw_dead_time_s,
            "raw_time_constant_s": self.identification.raw_time_constant_s,
            "settled": self.identification.settled,
            "fit_gain": fit.gain if fit else math.nan,
            "fit_dead_time_s": fit.dead_time_s if fit else math.nan,
            "fit_time_constant_s": fit.time_constant_s if fit else math.nan,
            "fit_nrmse": fit.nrmse if fit else math.nan,
            "speed_dead_time_s": self.speed_identification.dead_time_s,
            "speed_time_constant_s": self.speed_identification.time_constant_s,
            "string_delta_torque_ftlbf": self.string_delta_torque_nm / FTLBF,
            "steady_twist_deg": self.steady_twist_rad / DEG,
            "move_deg": self.move_deg,
            "top_drive_move_deg": self.top_drive_move_deg,
            "housing_move_deg": self.housing_move_deg,
            "wob_lbf": self.wob_n / LBF,
            "bit_depth_ft": self.length_m / FT,
            "nodes": self.nodes,
            "simulated_s": self.simulated_s,
            "wall_s": self.wall_s,
            "notes": "; ".join(self.notes),
        }


def _tail_mean(rec: StepRecord, values: np.ndarray, window_s: float) -> float:
    tail = rec.time_s >= rec.time_s[-1] - window_s
    return float(np.mean(values[tail]))


def step_test(case: Case | str | Path, method: str = "position", rpm: float = 60.0, *,
              move_deg: float | None = None, start_s: float | None = None,
              rotate_s: float = 30.0, hold_s: float = 20.0, max_hold_s: float = 120.0,
              window_s: float = 5.0, speed_window_s: float = 10.0, flow_gpm: float = 0.0,
              wob_lbf: float | None = None, fit: bool = True, plant: Any = None,
              wob_control_s: float | None = None) -> StepTestResult:
    """Measure T_d and τ of a case (see the module docstring for every rule).

    The speed run always comes first: it gives the string delta torque (analytical τ), the
    steady wind-up twist and, for ``method="speed"``, T_d and τ. For ``method="position"``
    the move defaults to the steady twist plus one turn, rounded up to whole turns (a smaller
    move stays trapped in the string by friction and never reaches the housing deep in a
    lateral); T_d and τ then come from the housing angle after that move. ``plant``: see
    :func:`record_step` (the analytical τ still uses the case's L, G and drill-pipe J).
    """
    if isinstance(case, (str, Path)):
        case = load_case(case)
    if method not in METHODS:
        raise DrillsimError(f"unknown method {method!r}; use one of {', '.join(METHODS)}",
                            where="--method")
    if not (math.isfinite(rpm) and rpm > 0):
        raise DrillsimError(f"must be > 0, got {rpm:g}", where="--rpm")
    if move_deg is not None and not (math.isfinite(move_deg) and move_deg > 0):
        raise DrillsimError(f"must be > 0, got {move_deg:g}", where="--move-deg")
    start = start_s if start_s is not None else (10.0 if wob_lbf is not None else 1.0)
    notes: list[str] = []
    from .model import build_model

    model = build_model(case)
    polar = pipe_polar_moment(model)
    g_mod = case.value("string", "shear_modulus_psi") * PSI
    length = model.string_length_m

    speed = record_step(case, "speed", rpm, start_s=start, rotate_s=rotate_s,
                        flow_gpm=flow_gpm, wob_lbf=wob_lbf, plant=plant,
                        wob_control_s=wob_control_s)
    omega_cmd = rpm * RPM
    t_on = turn_on_time(speed.time_s, speed.top_drive_speed_rad_s, omega_cmd, after=start,
                        baseline_window_s=window_s)
    ident_speed = identify_response(speed.time_s, speed.housing_speed_rad_s, t_on,
                                    window_s=speed_window_s, min_change=START_FRACTION * omega_cmd,
                                    initial_window_s=window_s)
    on_bottom = wob_lbf is not None
    checks = {"on_bottom": on_bottom,
              "wob_target_n": wob_lbf * LBF if wob_lbf is not None else None,
              "torque_limit_nm": case.value("rig", "top_drive_torque_limit_ftlbf") * FTLBF}
    speed_invalid = record_validity(speed, start, **checks)
    omega_td = _tail_mean(speed, speed.top_drive_speed_rad_s, speed_window_s)
    sdt = (_tail_mean(speed, speed.surface_torque_nm, speed_window_s)
           - _tail_mean(speed, speed.motor_torque_nm, speed_window_s))
    tau_a = analytical_time_constant(sdt, omega_td, length, g_mod, polar)
    if speed_invalid:
        notes.append(f"speed run: {speed_invalid}; no string delta torque")
        tau_a = math.nan
    twist = _tail_mean(speed, speed.top_drive_angle_rad - speed.housing_angle_rad,
                       speed_window_s)
    if not ident_speed.settled:
        tail = speed.time_s >= speed.time_s[-1] - speed_window_s
        spread = float(np.std(speed.housing_speed_rad_s[tail])) / RPM
        notes.append(f"housing speed still oscillating at the end of the speed run "
                     f"(std {spread:.1f} rpm over the last {speed_window_s:g} s)")
    pre = (speed.time_s <= start) & (speed.time_s >= start - window_s)
    wob = float(np.mean(speed.wob_n[pre])) if wob_lbf is not None else 0.0

    position = None
    if method == "speed":
        ident = ident_speed
        rec = speed
        u, y = speed.top_drive_speed_rad_s, speed.housing_speed_rad_s
        move = math.nan
    else:
        move = move_deg if move_deg is not None else 360.0 * math.ceil(
            (max(twist, 0.0) / DEG + 360.0) / 360.0 - 1e-9)
        position = record_step(case, "position", rpm, start_s=start, move_deg=move,
                               hold_s=hold_s, max_hold_s=max_hold_s, window_s=window_s,
                               flow_gpm=flow_gpm, wob_lbf=wob_lbf, plant=plant,
                               wob_control_s=wob_control_s)
        rec = position
        t_on = turn_on_time(position.time_s, position.top_drive_speed_rad_s, omega_cmd,
                            after=start, baseline_window_s=window_s)
        ident = identify_response(position.time_s, position.housing_angle_rad, t_on,
                                  window_s=window_s, min_change=max(0.005 * move, 0.5) * DEG,
                                  initial_window_s=window_s)
        u, y = position.top_drive_angle_rad, position.housing_angle_rad
        if not _still({"t": list(position.time_s), "ha": list(position.housing_angle_rad)},
                      window_s):
            notes.append(f"housing not still {max_hold_s:g} s after the move")
        if not ident.moved:
            notes.append(f"the housing did not move: a {move:g} deg move stays trapped in the "
                         "string (friction)")
    invalid = (speed_invalid if position is None
               else record_validity(position, start, **checks))
    if not invalid and not ident.moved:
        invalid = "the response did not move"
    if not invalid and not ident.initial_settled:
        invalid = (f"the response was not settled over the {window_s:g} s before the set-point "
                   f"change at {start:g} s (start the move later)")
    if invalid:
        notes.append(invalid)
    fit_result = None
    if fit and ident.moved and not invalid:
        try:
            fit_result = fit_fopdt(rec.time_s, u, y, ident.start_time_s,
                                   guess=(ident.change / max(abs(u[-1] - u[0]), 1e-12)
                                          * math.copysign(1.0, u[-1] - u[0]),
                                          ident.dead_time_s, max(ident.time_constant_s, 0.01)))
        except (ValueError, np.linalg.LinAlgError) as exc:  # pragma: no cover - defensive
            notes.append(f"FOPDT fit failed: {exc}")
    wall = speed.wall_s + (position.wall_s if position is not None else 0.0)
    simulated = float(speed.time_s[-1]) + (float(position.time_s[-1]) if position else 0.0)
    td_move = (float(position.top_drive_angle_rad[-1] - position.top_drive_angle_rad[0]) / DEG
               if position is not None else math.nan)
    h_move = (ident.change / DEG if position is not None else math.nan)
    td_value = math.nan if invalid else ident.dead_time_s
    return StepTestResult(
        method=method, rpm=rpm, dead_time_s=td_value,
        time_constant_s=math.nan if invalid else ident.time_constant_s,
        analytical_time_constant_s=tau_a, valid=not invalid, invalid_reason=invalid,
        setpoint_dead_time_s=td_value + (ident.start_time_s - start),
        identification=ident, fit=fit_result, speed_identification=ident_speed,
        string_delta_torque_nm=sdt, omega_rad_s=omega_td, length_m=length,
        pipe_polar_m4=polar, shear_modulus_pa=g_mod, steady_twist_rad=twist,
        move_deg=move, top_drive_move_deg=td_move, housing_move_deg=h_move, wob_n=wob,
        nodes=model.n_nodes, wall_s=wall, simulated_s=simulated, case_source=case.source,
        speed_record=speed, position_record=position, notes=notes)


# =========================================================================== plot


def plot_step_test(result: StepTestResult, path: Path, title: str = "") -> None:
    """Set point, top-drive and housing response with T_d and τ marked (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .timeseries import atomic_write

    rec = result.record
    ident = result.identification
    t = rec.time_s
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    ax = axes[0]
    ax.plot(t, rec.setpoint_rad_s / RPM, "k--", lw=1, label="top-drive set point")
    ax.plot(t, rec.top_drive_speed_rad_s / RPM, lw=1.2, label="top drive")
    ax.plot(t, rec.housing_speed_rad_s / RPM, lw=1.2, label="motor housing (bottom node)")
    ax.set_ylabel("speed [rpm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax = axes[1]
    ax.plot(t, (rec.top_drive_angle_rad - rec.top_drive_angle_rad[0]) / DEG, lw=1.2,
            label="top drive")
    ax.plot(t, (rec.housing_angle_rad - rec.housing_angle_rad[0]) / DEG, lw=1.2,
            label="motor housing (tool face, unwrapped)")
    ax.set_ylabel("angle [deg]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    marked = axes[1] if result.method == "position" else axes[0]
    scale = (1.0 / DEG) if result.method == "position" else (1.0 / RPM)
    offset = rec.housing_angle_rad[0] if result.method == "position" else 0.0
    if ident.moved and math.isfinite(ident.dead_time_s):
        t0 = ident.start_time_s
        t1 = t0 + ident.dead_time_s
        t2 = t1 + ident.time_constant_s
        y63 = (ident.initial + RISE_FRACTION * ident.change - offset) * scale
        yf = (ident.final - offset) * scale
        for a in axes:
            a.axvline(t0, color="grey", lw=0.8, ls=":")
            a.axvline(t1, color="tab:red", lw=0.8, ls="--")
            a.axvline(t2, color="tab:purple", lw=0.8, ls="--")
        marked.axhline(yf, color="grey", lw=0.6, ls=":")
        marked.plot([t2], [y63], "o", color="tab:purple")
        marked.annotate("", xy=(t1, y63 * 0.5), xytext=(t0, y63 * 0.5),
                        arrowprops={"arrowstyle": "<->", "color": "tab:red"})
        marked.text((t0 + t1) / 2, y63 * 0.5, f" T_d = {ident.dead_time_s:.2f} s",
                    color="tab:red", fontsize=8, va="bottom", ha="center")
        marked.annotate("", xy=(t2, y63), xytext=(t1, y63),
                        arrowprops={"arrowstyle": "<->", "color": "tab:purple"})
        marked.text((t1 + t2) / 2, y63, f" τ = {ident.time_constant_s:.2f} s",
                    color="tab:purple", fontsize=8, va="bottom", ha="center")
        if result.fit is not None and math.isfinite(result.fit.gain):
            u = (rec.top_drive_angle_rad if result.method == "position"
                 else rec.top_drive_speed_rad_s)
            keep = t >= ident.start_time_s - 0.5
            yfit = fopdt_response(t[keep], u[keep], result.fit.gain, result.fit.dead_time_s,
                                  result.fit.time_constant_s)
            base = (rec.housing_angle_rad if result.method == "position"
                    else rec.housing_speed_rad_s)[keep][0]
            marked.plot(t[keep], (yfit + base - offset) * scale, color="tab:green", lw=1,
                        ls="-.", label=f"FOPDT fit (T_d {result.fit.dead_time_s:.2f} s, "
                        f"τ {result.fit.time_constant_s:.2f} s, err "
                        f"{100 * result.fit.nrmse:.1f} %)")
            marked.legend(fontsize=8, loc="best")
    head = title or Path(result.case_source).stem
    axes[0].set_title(f"{head}: {result.method} test at {result.rpm:g} rpm, bit "
                      f"{result.length_m / FT:,.0f} ft — T_d {result.dead_time_s:.2f} s, "
                      f"τ {result.time_constant_s:.2f} s, analytical τ "
                      f"{result.analytical_time_constant_s:.2f} s", fontsize=9)
    fig.tight_layout()

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=110, format="png")

    atomic_write(Path(path), write)
    plt.close(fig)
