"""Control laws around the drill-string model: the one place they are defined.

Used both by the in-process standalone runner and by the controller FMUs, so everything
here is a plain class with a small state dict of floats (``get_state``/``set_state``) and no
FMI dependency. Units are SI; angles of the top drive are rad (unwrapped, clockwise +),
tool faces are deg. Every ``step`` takes ``dt_s``, the time since the previous call (for
the first call: the step the output will be held for).

Blocks (docs/bring_your_own_controller.md):

- :class:`HoistPI`: block-velocity set point and measurement [m/s, + downward] → hook load [N].
- :class:`DrillingLimits`: the autodriller's WOB and motor-ΔP limits, overriding the
  block-velocity set point before it reaches :class:`HoistPI`.
- :class:`TopDrivePI`: top-drive speed set point and measurement [rad/s] → torque [N·m].
- :class:`ToolFaceController`: tool-face set point and the late, sampled MWD tool face [deg],
  plus the top-drive angle [rad] → top-drive speed set point [rad/s]. Its law is designed
  from (K, T_d, τ) by :mod:`drillsim.control.toolface_design`: a Smith predictor by default
  (``controllers.tool_face_law = "predictor"``), or move-and-wait (``"wait"``).

Tuning (:func:`tune_top_drive_pi`, :func:`tune_hoist_pi`) is pole placement on a rigid-body
plant 1/(M s); see :func:`tune_rigid_body_pi`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from drillsim.errors import DrillsimError
from drillsim.units import DEG, RPM

__all__ = [
    "DEFAULT_HOIST_BANDWIDTH_RAD_S",
    "DEFAULT_TOP_DRIVE_BANDWIDTH_RAD_S",
    "DrillingLimits",
    "TI_BANDWIDTH_FACTOR",
    "HoistPI",
    "limit_gains",
    "PIController",
    "ToolFaceController",
    "TopDrivePI",
    "tune_hoist_pi",
    "tune_rigid_body_pi",
    "tune_top_drive_pi",
    "wrap_angle_deg",
]

#: Top-drive speed loop bandwidth [rad/s] on the top-drive inertia alone. Fast against the
#: tool-face dynamics (dead time 1-10 s, time constant 2-20 s, i.e. < 0.5 rad/s) so the
#: tool-face controller sees an almost ideal speed source (a speed step is reached in
#: 2/ωc = 0.4 s, peak at 0.8 s); slow against a VFD torque loop
#: (~100 rad/s) and against a 0.01-0.02 s communication step (ωc·h ≤ 0.1).
DEFAULT_TOP_DRIVE_BANDWIDTH_RAD_S = 5.0
#: Draw-works block-speed loop bandwidth [rad/s] on block + string mass. An ROP set point
#: changes over minutes, so reaching a speed step in 2/ωc = 1 s (peak at 2 s) is ample;
#: staying below the string's lowest axial mode (π·c/(2L) ≈ 3 rad/s for 2.5 km of steel
#: pipe) and the draw-works' own response avoids exciting axial vibration through the hook.
DEFAULT_HOIST_BANDWIDTH_RAD_S = 2.0
#: ti = TI_BANDWIDTH_FACTOR / ωc puts both closed-loop poles at −ωc/2 (ζ = 1).
TI_BANDWIDTH_FACTOR = 4.0


def wrap_angle_deg(x: float) -> float:
    """Wrap an angle [deg] to (−180, 180]."""
    if not math.isfinite(x):
        raise DrillsimError("angle must be finite", where="wrap_angle_deg")
    y = math.fmod(x, 360.0)  # (−360, 360), sign of x
    if y > 180.0:
        y -= 360.0
    elif y <= -180.0:
        y += 360.0
    return y


def _finite(value: float, name: str, where: str | None = None) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise DrillsimError(f"{name} must be finite, got {value!r}", where=where or name)
    return v


def _positive(value: float, name: str, allow_inf: bool = False) -> float:
    v = float(value)
    if math.isnan(v) or v <= 0.0 or (math.isinf(v) and not allow_inf):
        rule = "must be > 0" + ("" if allow_inf else " and finite")
        raise DrillsimError(f"{name} {rule}, got {value!r}", where=name)
    return v


def _dt(dt_s: float) -> float:
    v = float(dt_s)
    if not math.isfinite(v) or v < 0.0:
        raise DrillsimError(f"dt_s must be finite and >= 0, got {dt_s!r}", where="dt_s")
    return v


# --------------------------------------------------------------------------- PI control


class PIController:
    """Discrete PI: ``u = bias + kp·(e + I/ti)``, ``e = setpoint − measurement``, clipped.

    The integral is backward Euler, ``I_k = I_{k−1} + e_k·dt`` (the current error is
    integrated before the output is formed). Anti-windup by conditional integration: the
    step's integration is skipped when the unclipped output is beyond a limit and the error
    drives it further beyond (sign of ``kp/ti·e``); ``anti_windup=False`` disables this (for
    comparison only). ``ti_s = inf`` gives a P controller. ``kp`` may be negative (reverse
    acting, see :class:`HoistPI`). State: ``{"integral": I [unit of e × s], "output": u}``.
    """

    def __init__(
        self,
        kp: float,
        ti_s: float,
        bias: float = 0.0,
        out_min: float = -math.inf,
        out_max: float = math.inf,
        anti_windup: bool = True,
    ) -> None:
        self.kp = _finite(kp, "kp")
        self.ti_s = _positive(ti_s, "ti_s", allow_inf=True)
        self.bias = _finite(bias, "bias")
        lo, hi = float(out_min), float(out_max)
        if math.isnan(lo) or math.isnan(hi) or lo > hi or lo == math.inf or hi == -math.inf:
            raise DrillsimError(
                f"output limits need out_min <= out_max, got [{out_min!r}, {out_max!r}]",
                where="out_min/out_max",
            )
        self.out_min, self.out_max = lo, hi
        self.anti_windup = bool(anti_windup)
        self.integral = 0.0
        self.output = self._clip(self.bias)

    def _clip(self, u: float) -> float:
        return min(max(u, self.out_min), self.out_max)

    def _raw(self, e: float, integral: float) -> float:
        i_term = 0.0 if math.isinf(self.ti_s) else integral / self.ti_s
        return self.bias + self.kp * (e + i_term)

    @property
    def saturated(self) -> bool:
        """True when the last output sat at a limit."""
        return self.output <= self.out_min or self.output >= self.out_max

    def step(self, setpoint: float, measurement: float, dt_s: float) -> float:
        """Advance by ``dt_s`` [s] with the current set point and measurement; return u."""
        e = _finite(setpoint, "setpoint") - _finite(measurement, "measurement")
        dt = _dt(dt_s)
        if not math.isinf(self.ti_s):
            candidate = self.integral + e * dt
            u_try = self._raw(e, candidate)
            drive = self.kp * e  # sign of du/dI · e (ti > 0)
            winding = (u_try > self.out_max and drive > 0.0) or (
                u_try < self.out_min and drive < 0.0
            )
            if not (self.anti_windup and winding):
                self.integral = candidate
        self.output = self._clip(self._raw(e, self.integral))
        return self.output

    def preset_output(self, output: float, error: float = 0.0) -> None:
        """Set the integral so the next output is ``output`` at ``error`` (bumpless start)."""
        u = _finite(output, "output")
        if math.isinf(self.ti_s) or self.kp == 0.0:
            self.integral = 0.0
        else:
            self.integral = ((u - self.bias) / self.kp - float(error)) * self.ti_s
        self.output = self._clip(self._raw(float(error), self.integral))

    def reset(self) -> None:
        """Zero the integral; the output returns to the (clipped) bias."""
        self.integral = 0.0
        self.output = self._clip(self.bias)

    def get_state(self) -> dict[str, float]:
        """The full internal state as a dict of floats."""
        return {"integral": self.integral, "output": self.output}

    def set_state(self, state: Mapping[str, float]) -> None:
        """Restore a state from :meth:`get_state`."""
        missing = {"integral", "output"} - set(state)
        if missing:
            raise DrillsimError(f"state lacks {sorted(missing)}", where="PIController.set_state")
        self.integral = _finite(state["integral"], "integral", "PIController.set_state")
        self.output = _finite(state["output"], "output", "PIController.set_state")


class _RigPI:
    """What the rig's PI loops share: a :class:`PIController` inside, named for its job."""

    _pi: PIController

    @property
    def ti_s(self) -> float:
        """Integral time [s]."""
        return self._pi.ti_s

    @property
    def output(self) -> float:
        """Last output (hook load [N] or torque [N·m])."""
        return self._pi.output

    @property
    def saturated(self) -> bool:
        """True when the last output sat at a limit."""
        return self._pi.saturated

    def step(self, setpoint: float, measurement: float, dt_s: float) -> float:
        """Advance by ``dt_s`` [s] and return the new output."""
        return self._pi.step(setpoint, measurement, dt_s)

    def preset_output(self, output: float) -> None:
        """Start bumplessly at ``output``."""
        self._pi.preset_output(output)

    def reset(self) -> None:
        """Zero the integral."""
        self._pi.reset()

    def get_state(self) -> dict[str, float]:
        """``{"integral": ∫e dt, "output": last output}``."""
        return self._pi.get_state()

    def set_state(self, state: Mapping[str, float]) -> None:
        """Restore a state from :meth:`get_state`."""
        self._pi.set_state(state)


class HoistPI(_RigPI):
    """Draw-works block-speed PI: block velocity [m/s, + downward] → hook load [N, + up].

    More hook load lifts the block (slows its descent), so the law is reverse acting::

        hook_load = bias − kp·(e + ∫e dt / ti),   e = v_set − v,   kp > 0

    clipped to ``[0, max_hook_load_n]`` with conditional-integration anti-windup. A descent
    slower than the set point (v < v_set, e > 0) lowers the hook load; a too-fast descent
    raises it. ``hook_load_bias_n`` is typically the static hook load (block + buoyed
    string − wanted WOB); :meth:`preset_output` gives a bumpless start instead.
    ``step(block_velocity_setpoint, block_velocity, dt_s)`` returns the hook load [N].
    """

    def __init__(
        self,
        kp: float,
        ti_s: float,
        hook_load_bias_n: float = 0.0,
        max_hook_load_n: float = math.inf,
        anti_windup: bool = True,
    ) -> None:
        kp = _finite(kp, "kp")
        if kp < 0.0:
            raise DrillsimError(f"kp must be >= 0 [N per m/s], got {kp!r}", where="kp")
        hi = float(max_hook_load_n)
        if math.isnan(hi) or hi <= 0.0:
            raise DrillsimError(
                f"max_hook_load_n must be > 0, got {max_hook_load_n!r}", where="max_hook_load_n"
            )
        self.kp = kp
        self._pi = PIController(-kp, ti_s, hook_load_bias_n, 0.0, hi, anti_windup)

    @property
    def hook_load_bias_n(self) -> float:
        """Hook load at zero error and integral [N]."""
        return self._pi.bias

    @property
    def max_hook_load_n(self) -> float:
        """Upper hook-load limit [N]."""
        return self._pi.out_max


class DrillingLimits:
    """The autodriller's limits on the block-velocity set point [m/s, + downward]: a WOB limit
    and a motor differential-pressure limit (the stall guard), min-selected with the set point.

    Each limit is a PI on its margin in WOB terms, ``e = W_max − W`` or
    ``e = (ΔP_max − ΔP)·wob_per_pa`` [N] (``wob_per_pa``: the WOB that makes one Pa of motor
    ΔP on bottom), with one shared integral ``v_i`` (velocity form)::

        v_x = v_i + kp·(e_x + e_x·dt/ti),   v_cmd = min(v_set, v_x of the tighter limit)

    While no limit binds, ``v_i`` tracks ``v_set`` (no windup, a bumpless take-over); while one
    binds, ``v_i`` integrates its margin, so the held limit has no offset. The plant the
    limit loop sees is the string's axial stiffness k between block and bit, dW/dt = k·v on a
    stalled bit: gains by pole placement on it (:func:`limit_gains`). A limit of ``inf`` is
    off. ``binding``: the limit that set the last command ("", "wob", "differential_pressure").
    State: ``{"integral_m_s": v_i}`` (inf: tracking).
    """

    def __init__(self, max_wob_n: float = math.inf, max_differential_pa: float = math.inf,
                 kp_m_s_per_n: float = 1.0e-6, ti_s: float = 8.0,
                 wob_per_pa: float = 1.0) -> None:
        self.max_wob_n = _positive(max_wob_n, "max_wob_n", allow_inf=True)
        self.max_differential_pa = _positive(max_differential_pa, "max_differential_pa",
                                             allow_inf=True)
        self.kp_m_s_per_n = _positive(kp_m_s_per_n, "kp_m_s_per_n")
        self.ti_s = _positive(ti_s, "ti_s")
        self.wob_per_pa = _positive(wob_per_pa, "wob_per_pa")
        self.integral_m_s = math.inf
        self.binding = ""

    @property
    def enabled(self) -> bool:
        """True when either limit is set."""
        return math.isfinite(self.max_wob_n) or math.isfinite(self.max_differential_pa)

    def step(self, setpoint_m_s: float, wob_n: float, differential_pa: float,
             dt_s: float) -> float:
        """Advance by ``dt_s`` [s]; the block-velocity command [m/s, + downward]."""
        v_set = _finite(setpoint_m_s, "block_velocity_setpoint")
        wob = _finite(wob_n, "wob")
        dp = _finite(differential_pa, "motor_differential_pressure")
        dt = _dt(dt_s)
        margins = []
        if math.isfinite(self.max_wob_n):
            margins.append(("wob", self.max_wob_n - wob))
        if math.isfinite(self.max_differential_pa):
            margins.append(("differential_pressure",
                            (self.max_differential_pa - dp) * self.wob_per_pa))
        base = self.integral_m_s if math.isfinite(self.integral_m_s) else v_set
        best, name, margin = v_set, "", 0.0
        for which, e in margins:
            v = base + self.kp_m_s_per_n * e * (1.0 + dt / self.ti_s)
            if v < best:
                best, name, margin = v, which, e
        self.binding = name
        if not name:
            self.integral_m_s = math.inf  # tracking the set point
            return v_set
        self.integral_m_s = base + self.kp_m_s_per_n * margin * dt / self.ti_s
        return best

    def reset(self) -> None:
        """Back to tracking the set point."""
        self.integral_m_s = math.inf
        self.binding = ""

    def get_state(self) -> dict[str, float]:
        """``{"integral_m_s": v_i}`` (inf while tracking)."""
        return {"integral_m_s": self.integral_m_s}

    def set_state(self, state: Mapping[str, float]) -> None:
        """Restore a state from :meth:`get_state`."""
        if "integral_m_s" not in state:
            raise DrillsimError("state lacks integral_m_s", where="DrillingLimits.set_state")
        v = float(state["integral_m_s"])
        if math.isnan(v) or v == -math.inf:
            raise DrillsimError(f"integral_m_s must be a number or inf, got {v!r}",
                                where="DrillingLimits.set_state")
        self.integral_m_s = v


def limit_gains(axial_stiffness_n_per_m: float, bandwidth_rad_s: float
                ) -> tuple[float, float]:
    """:class:`DrillingLimits` gains ``(kp [m/s per N], ti [s])`` for a string of axial
    stiffness k between block and bit: the plant W/v = k/s (a stalled bit), pole placement as
    :func:`tune_rigid_body_pi` with M = 1/k (double closed-loop pole at −ω/2). A drilling bit
    adds damping (the pole k/D_bit, D_bit = dWOB/dROP)."""
    k = _positive(axial_stiffness_n_per_m, "axial_stiffness_n_per_m")
    return tune_rigid_body_pi(1.0 / k, bandwidth_rad_s)


class TopDrivePI(_RigPI):
    """Top-drive speed PI: speed [rad/s, clockwise +] → motor torque [N·m, clockwise +].

    ``torque = bias + kp·(e + ∫e dt / ti)``, ``e = ω_set − ω``, clipped to
    ``±torque_limit_nm`` with conditional-integration anti-windup.
    ``step(speed_setpoint, speed, dt_s)`` returns the torque [N·m].
    """

    def __init__(
        self,
        kp: float,
        ti_s: float,
        torque_limit_nm: float = math.inf,
        bias_nm: float = 0.0,
        anti_windup: bool = True,
    ) -> None:
        kp = _finite(kp, "kp")
        if kp < 0.0:
            raise DrillsimError(f"kp must be >= 0 [N·m per rad/s], got {kp!r}", where="kp")
        lim = _positive(torque_limit_nm, "torque_limit_nm", allow_inf=True)
        self.kp = kp
        self._pi = PIController(kp, ti_s, bias_nm, -lim, lim, anti_windup)

    @property
    def torque_limit_nm(self) -> float:
        """Symmetric torque limit [N·m]."""
        return self._pi.out_max

    @property
    def bias_nm(self) -> float:
        """Torque at zero error and integral [N·m]."""
        return self._pi.bias


# --------------------------------------------------------------------------- tuning


def tune_rigid_body_pi(
    inertia: float, bandwidth_rad_s: float, ti_factor: float = TI_BANDWIDTH_FACTOR
) -> tuple[float, float]:
    """PI gains for the rigid-body plant P(s) = 1/(M s), by pole placement.

    With C(s) = kp·(1 + 1/(ti s)) the closed-loop characteristic polynomial is
    ``s² + (kp/M)·s + kp/(M·ti)``. Choosing ``kp = M·ωc`` and ``ti = ti_factor/ωc`` gives
    ``2ζωn = ωc`` and ``ωn² = ωc²/ti_factor``; the default ``ti_factor = 4`` puts a double
    pole at ``s = −ωc/2`` (ζ = 1). The loop gain crosses 0 dB at ≈ 1.03·ωc with a phase margin
    of ≈ 76° and infinite gain margin. The PI zero at −ωc/4 makes the set-point step
    response overshoot by e⁻² ≈ 13.5 % (ramp set points or filter them if that matters).
    Valid while the communication step h satisfies ωc·h ≲ 0.1.

    ``inertia`` is M [kg] or J [kg·m²]; returns ``(kp, ti_s)``.
    """
    m = _positive(inertia, "inertia")
    wc = _positive(bandwidth_rad_s, "bandwidth_rad_s")
    f = _positive(ti_factor, "ti_factor")
    return m * wc, f / wc


def tune_top_drive_pi(
    inertia_kgm2: float, bandwidth_rad_s: float = DEFAULT_TOP_DRIVE_BANDWIDTH_RAD_S
) -> tuple[float, float]:
    """Top-drive speed PI ``(kp [N·m·s/rad], ti [s])`` for 1/(J s), J the top-drive inertia.

    Pole placement as in :func:`tune_rigid_body_pi` (kp = J·ωc, ti = 4/ωc, double pole at
    −ωc/2). The string hanging below is treated as a load disturbance that the integral
    rejects. Default ωc = 5 rad/s (see ``DEFAULT_TOP_DRIVE_BANDWIDTH_RAD_S``); e.g. J =
    25 000 lbm·ft² = 1053 kg·m² gives kp ≈ 5.3e3 N·m·s/rad, ti = 0.8 s.
    """
    return tune_rigid_body_pi(inertia_kgm2, bandwidth_rad_s)


def tune_hoist_pi(
    mass_kg: float, bandwidth_rad_s: float = DEFAULT_HOIST_BANDWIDTH_RAD_S
) -> tuple[float, float]:
    """Block-speed PI ``(kp [N·s/m], ti [s])`` for 1/(m s), m = block + string mass [kg].

    Pole placement as in :func:`tune_rigid_body_pi` (kp = m·ωc, ti = 4/ωc); use the gains
    with :class:`HoistPI`, which applies the minus sign (hook load lifts the block). Default
    ωc = 2 rad/s (see ``DEFAULT_HOIST_BANDWIDTH_RAD_S``); e.g. m = 1e5 kg gives kp = 2e5
    N·s/m, ti = 2 s.
    """
    return tune_rigid_body_pi(mass_kg, bandwidth_rad_s)


# --------------------------------------------------------------------------- tool face

_IDLE = 0.0
_PROFILE = 1.0  # commanding the speed profile
_SETTLE = 2.0  # command 0, waiting for the top drive to stop, correcting if short

# the shaped orienting move (ToolFaceController "orient")
_ORIENT_NONE = 0.0
_ORIENT_MOVE = 1.0  # move 1 (overdriven) under way
_ORIENT_WAIT = 2.0  # move 1 done, waiting for the counter-move's start
_ORIENT_COUNTER = 3.0  # the counter-move under way

_STILL_TIME_S = 0.5  # the top drive counts as stopped after this long below settled speed
_REACTIVE_KEEP_S = 0.1  # the reactive model's history is kept at this spacing
MAX_TOOL_FACE_GAIN = 10.0  # largest tool-face gain (fraction of the error turned per move)


class ToolFaceController:
    """Sampled move-and-wait tool-face control: set point + MWD tool face → top-drive speed.

    **Decide.** On each new, trustworthy MWD value (a change of value, or ``new_sample=True``)
    while idle, ``e = wrap(set point − MWD)`` in (−180, 180] deg. If ``|e| > deadband_deg``
    the top drive is to turn by ``Δθ = gain·e`` (clockwise + raises the tool face; in steady
    state, friction broken, the tool face follows the top-drive angle one to one), i.e. to
    the target angle ``θ_start + Δθ`` with θ the measured ``top_drive_angle``.

    **Move.** A trapezoidal speed profile whose integral is exactly the remaining angle:
    speed ≤ ``max_speed_rpm``, ramped at ``acceleration_rpm_per_s``, braking as
    ``sqrt(2·a·remaining)``, at least ``min_speed_rpm``; the last step is shortened so the
    integrated command lands on the target. Because a speed loop with integral action has
    unity DC gain, the top drive ends at the integrated command without the overshoot a
    profile closed on the lagging measured angle would give. Then the command is 0 until the
    measured angle has been still (< ``settled_speed_rpm``) for 0.5 s; if the measured angle
    then misses the target by more than ``angle_tolerance_deg`` a corrective profile turns
    the difference (at most ``max_corrections``). A move is abandoned after
    ``move_timeout_s``.

    **Wait.** An MWD sample is trusted again only if it was taken at least
    ``dead_time_s + settle_factor·time_constant_s`` after the move ended (sample time =
    arrival − ``mwd_latency_s``): older samples reflect pre-move states. A trusted sample
    stays usable until the next move, so a set-point change while idle acts at once.

    **Predictor** (``predictor=True``: a Smith predictor on the FOPDT model). Instead of
    waiting for the plant to settle, the law trusts the first sample taken after a move
    ended and corrects the part of each past move the sample cannot show yet: with the
    moves Δθ_i [measured top-drive turns, acting at their midpoints t_i] the predicted
    eventual tool face is ``MWD + K·Σ Δθ_i·(1 − f(t_s − t_i))``, with t_s the sample time,
    K = ``plant_gain`` and f the FOPDT unit-step response (0 before ``dead_time_s``, then
    1 − e^(−(t − T_d)/τ)); the error is taken from that prediction. Moves whose response is
    complete at the sample time are forgotten. A right model decides at every MWD sample
    without over-correcting; a model whose τ is too short predicts moves as done that are
    still on their way and over-corrects (the field's "chasing the tool face").

    **Shaped orienting move** (predictor law only, ``orient_overdrive`` A > 1; the wait law
    ignores both ``orient_*`` keywords). A decision with ``|e| > orient_threshold_deg`` turns
    the top drive by ``A·g·e`` (move 1, measured turn Δθ₁, midpoint t₁), then a counter-move
    of ``−(A−1)/A·Δθ₁`` whose profile midpoint is ``τ·ln(A/(A−1))`` after move 1's (input
    shaping for the first-order plant; T_d delays both moves alike). On the model the tool
    face then rises monotonically and arrives at the target ``MWD + g·K·e`` exactly at
    ``t₁ + T_d + τ·ln(A/(A−1))`` and stays (0.69 τ for A = 2; one move of g·e needs
    ``τ·ln(|e|/band)``, 1.9 τ from 100° into ±15°); the net turn is g·e. From the start of
    move 1 to the end of the counter-move no MWD decision is taken (samples are recorded);
    both moves enter the predictor's past moves like any other. Not shaped (an ordinary
    move) when τ = 0 or ``τ·ln(A/(A−1))`` is shorter than move 1 takes (its profile plus the
    0.5 s stop check). The counter-move starts no earlier than move 1 has ended (late if
    move 1 needed corrections); it is skipped when below ``angle_tolerance_deg``. Its delay
    is fixed at the decision and its angle at the end of move 1: a :meth:`retune` during the
    sequence changes neither. A set point turned off abandons the sequence. Model error
    (docs/tool_face_control.md): with the model τ r times the plant's the tool face peaks
    at ``A·(1 − ((A−1)/A)^r)`` of the way (A = 2, r = 2: 1.5, an overshoot of half the
    error), with r < 1 it stops short and creeps in (r = 0.5: 59 % of the way at the
    counter-move). So that such a residual is not shaped again (with r = 2 each sequence
    would overshoot the last: a slowly decaying swing), a sequence is followed by ordinary
    moves until the set point changes by more than the deadband, control is switched off
    and on, or :attr:`memory_s` has passed; with a right model there is no residual to
    shape. ``orient_threshold_deg`` (default 30°, twice a ±15° band): below it one
    move of g·e enters ±15° within τ·ln 2 = 0.69 τ, as soon as the A = 2 sequence ends, so
    shaping would gain little while blinding the law to MWD for 0.69 τ and risking an
    overshoot of up to half the error with a model τ 2× too long; these small errors are
    the holding corrections (reactive-torque drift), the large ones the orienting moves.

    **Reactive-torque feedforward** (predictor law, ``reactive_gain_deg_per_pa`` K_r ≠ 0,
    the motor's differential pressure passed to :meth:`step`). On bottom the stator's
    reactive torque turns the tool face left, by K_r·ΔP once the twist has settled. The
    controller models that walk as a first-order lag of τ on K_r·ΔP (no dead time: the torque
    acts beside the tool face), r(t). The prediction adds what the pressure measured now is
    still to bring after the sample, ``K_r·ΔP − r(t_s)``, so the law turns against a walk
    the MWD cannot show yet (docs/tool_face_control.md). :meth:`release_twist` restarts the
    model (a connection releases the string's torque); :meth:`set_reactive_gain` follows a
    longer string. K_r = 0 (the default) is the law without it, bit for bit.

    ``active=False`` or a NaN set point disables control (output 0, any move abandoned); a
    NaN MWD value means "no sample yet". Output is 0 whenever no move is under way.

    ``gain`` in (0, 10]: with one move per trusted, settled sample the error shrinks by
    1 − gain·K per sample for a plant steady-state gain K (tool-face degrees per degree of
    top-drive turn), so the loop converges for 0 < gain·K < 2; the default 0.8 tolerates K up
    to 2.5 and is within 4 % of a step after two moves at K = 1. A plant with K < 1 (friction
    traps part of each move while sliding) needs gain > 1. :func:`drillsim.control.toolface_design.
    design_tool_face` picks ``gain`` and ``settle_factor`` from (K, T_d, τ) and the MWD timing
    for a stated phase margin.

    Limitation: with value-change detection a new sample repeating the previous value
    exactly is missed; pass ``new_sample`` from the telemetry when it is available.
    Profiles assume roughly equal steps ``dt_s``.

    **Retune** (:meth:`retune`, e.g. from :class:`drillsim.autotune.tuner.ToolFaceTuner`): a
    new model (K, T_d, τ) while running. A controller made by :meth:`from_design` is
    redesigned as :func:`~drillsim.control.toolface_design.design_tool_face` would design it
    (same MWD timing, phase margin and law; a gain or settle factor given by hand stays);
    one constructed directly keeps its loop gain ``gain·K`` and settle factor. Bumpless: a
    move under way ends at the target it was decided with (the command goes on unchanged);
    the wait after the last move becomes ``T_d + settle_factor·τ`` of the new model; the
    predictor keeps its past moves (measured turns and times: facts, not model states) and
    from now on evaluates them with the new model; the next decision is on the next new
    MWD sample (a retune never starts a move by itself). After :attr:`memory_s` without a
    move the retuned controller acts exactly as one constructed with the new design.

    State (floats): mode (0 idle, 1 profile, 2 settle), clock [s], mwd [deg, NaN none],
    sample_valid (0/1), sample_time [s], target, ref, theta_prev, move_theta0 [rad],
    direction (±1), command [rad/s], settle_time, move_start, still_time [s], corrections,
    moves; ``pending``: the predictor's past moves, a list of [t_i s, Δθ_i rad]; ``design``:
    the active model and law (plant_gain, dead_time_s, time_constant_s, gain,
    settle_factor) and the retunes so far. Shaped orienting move: orient (0 none, 1 move 1,
    2 waiting for the counter-move, 3 counter-move), orient_delay [s], orient_time (the
    counter-move's start) [s], orient_angle [rad], orient_mid (move 1's profile midpoint,
    NaN until its profile ended) [s], orient_sp (set point of the last shaped decision
    [deg], NaN none), orient_end (when that sequence ended) [s]; a state without them
    restores as "no sequence". Reactive feedforward: reactive (r [deg]), reactive_input (the
    last ΔP [Pa], NaN none) and ``reactive_history`` (r every 0.1 s over the MWD latency, a
    list of [t s, r deg]); a state without them restores as "no twist".
    """

    _KEYS = (
        "mode",
        "clock",
        "mwd",
        "sample_valid",
        "sample_time",
        "target",
        "ref",
        "theta_prev",
        "move_theta0",
        "direction",
        "command",
        "settle_time",
        "move_start",
        "still_time",
        "corrections",
        "moves",
    )
    #: state of the shaped orienting move (optional in set_state: default no sequence)
    _ORIENT_KEYS = ("orient", "orient_delay", "orient_time", "orient_angle", "orient_mid",
                    "orient_sp", "orient_end")

    def __init__(
        self,
        dead_time_s: float,
        time_constant_s: float,
        *,
        gain: float = 0.8,
        deadband_deg: float = 5.0,
        max_speed_rpm: float = 10.0,
        acceleration_rpm_per_s: float = 10.0,
        min_speed_rpm: float = 0.5,
        angle_tolerance_deg: float = 1.0,
        settled_speed_rpm: float = 0.1,
        max_corrections: int = 2,
        move_timeout_s: float = 60.0,
        settle_factor: float = 3.0,
        mwd_latency_s: float = 0.0,
        predictor: bool = False,
        plant_gain: float = 1.0,
        orient_overdrive: float = 1.0,
        orient_threshold_deg: float = 30.0,
        reactive_gain_deg_per_pa: float = 0.0,
    ) -> None:
        def nonneg(v: float, name: str) -> float:
            x = _finite(v, name)
            if x < 0.0:
                raise DrillsimError(f"{name} must be >= 0, got {v!r}", where=name)
            return x

        self.dead_time_s = nonneg(dead_time_s, "dead_time_s")
        self.time_constant_s = nonneg(time_constant_s, "time_constant_s")
        g = _positive(gain, "gain")
        if g > MAX_TOOL_FACE_GAIN:
            raise DrillsimError(f"gain must be in (0, {MAX_TOOL_FACE_GAIN:g}], got {gain!r}",
                                where="gain")
        self.gain = g
        self.deadband_deg = nonneg(deadband_deg, "deadband_deg")
        self.max_speed = _positive(max_speed_rpm, "max_speed_rpm") * RPM
        self.acceleration = _positive(acceleration_rpm_per_s, "acceleration_rpm_per_s") * RPM
        self.min_speed = nonneg(min_speed_rpm, "min_speed_rpm") * RPM
        if self.min_speed > self.max_speed:
            raise DrillsimError(
                "min_speed_rpm must not exceed max_speed_rpm", where="min_speed_rpm"
            )
        self.angle_tolerance = _positive(angle_tolerance_deg, "angle_tolerance_deg") * DEG
        self.settled_speed = _positive(settled_speed_rpm, "settled_speed_rpm") * RPM
        n_corr = nonneg(max_corrections, "max_corrections")
        if n_corr != int(n_corr):
            raise DrillsimError("max_corrections must be an integer", where="max_corrections")
        self.max_corrections = int(n_corr)
        self.move_timeout_s = _positive(move_timeout_s, "move_timeout_s")
        self.settle_factor = nonneg(settle_factor, "settle_factor")
        self.mwd_latency_s = nonneg(mwd_latency_s, "mwd_latency_s")
        if not isinstance(predictor, bool | int | float) or predictor not in (0, 1):
            raise DrillsimError(f"predictor must be true or false, got {predictor!r}",
                                where="predictor")
        self.predictor = bool(predictor)
        self.plant_gain = _positive(plant_gain, "plant_gain")
        a = _finite(orient_overdrive, "orient_overdrive")
        if a < 1.0:
            raise DrillsimError(f"orient_overdrive must be >= 1 (1: off), got "
                                f"{orient_overdrive!r}", where="orient_overdrive")
        self.orient_overdrive = a
        self.orient_threshold_deg = nonneg(orient_threshold_deg, "orient_threshold_deg")
        self.reactive_gain_deg_per_pa = _finite(reactive_gain_deg_per_pa,
                                                "reactive_gain_deg_per_pa")
        self.design: Any = None  # the ToolFaceDesign of from_design / the last retune
        self._redesign: dict[str, Any] | None = None  # how from_design designed it
        self.retunes = 0
        self.reset()

    @classmethod
    def from_design(cls, design: Any, *, gain: float | None = None,
                    settle_factor: float | None = None, **kwargs: Any) -> ToolFaceController:
        """The controller of a :class:`~drillsim.control.toolface_design.ToolFaceDesign`
        (``kwargs``: the other keywords of the class), redesigned the same way on
        :meth:`retune`; ``gain`` / ``settle_factor`` given here replace the designed ones now
        and after every retune."""
        law = {**design.controller_kwargs(), **kwargs}
        hand = {"gain": gain, "settle_factor": settle_factor}
        law.update({k: v for k, v in hand.items() if v is not None})
        ctl = cls(**law)
        ctl.design = ctl._with_orient(design) if hasattr(design, "orient_overdrive") else design
        ctl._redesign = {"mwd_period_s": design.mwd_period_s,
                         "mwd_latency_s": design.mwd_latency_s,
                         "phase_margin_deg": design.target_phase_margin_deg,
                         "law": "predictor" if design.predictor else "wait", **hand}
        return ctl

    def _with_orient(self, design: Any) -> Any:
        """``design`` (a ToolFaceDesign) with the orienting and reactive keywords actually
        in force."""
        return dataclasses.replace(design, orient_overdrive=self.orient_overdrive,
                                   orient_threshold_deg=self.orient_threshold_deg,
                                   reactive_gain_deg_per_pa=self.reactive_gain_deg_per_pa)

    def set_reactive_gain(self, gain_deg_per_pa: float) -> None:
        """A new reactive-torque gain K_r [deg/Pa] (the string changed, e.g. a stand
        longer); the modelled twist rescales with it (0: feedforward off)."""
        k = _finite(gain_deg_per_pa, "reactive_gain_deg_per_pa")
        old = self.reactive_gain_deg_per_pa
        scale = k / old if old != 0.0 else 0.0
        self._s["reactive"] *= scale
        self._reactive_history = [[t, r * scale] for t, r in self._reactive_history]
        self.reactive_gain_deg_per_pa = k
        if self.design is not None:
            self.design = self._with_orient(self.design)

    @property
    def memory_s(self) -> float:
        """How long a past move influences the law [s]: the predictor forgets a move once
        its model response is complete to 1e-6 (T_d + ln(1e6)·τ); the wait law waits
        :attr:`wait_s`."""
        if self.predictor:
            return self.dead_time_s + math.log(1e6) * self.time_constant_s
        return self.wait_s

    def retune(self, plant_gain: float, dead_time_s: float, time_constant_s: float) -> None:
        """Redesign for the model K [-], T_d [s], τ [s] while running, bumplessly (class
        docstring). A design that fails (DrillsimError) leaves the controller unchanged."""
        k = _positive(plant_gain, "plant_gain")
        td = _finite(dead_time_s, "dead_time_s")
        tau = _finite(time_constant_s, "time_constant_s")
        if td < 0.0 or tau < 0.0:
            raise DrillsimError(f"T_d and tau must be >= 0, got {td!r}, {tau!r}",
                                where="ToolFaceController.retune")
        design = None
        if self._redesign is not None:
            from drillsim.control.toolface_design import FopdtPlant, design_tool_face

            r = self._redesign
            design = design_tool_face(FopdtPlant(td, tau, k), mwd_period_s=r["mwd_period_s"],
                                      mwd_latency_s=r["mwd_latency_s"],
                                      phase_margin_deg=r["phase_margin_deg"], law=r["law"])
            gain = design.gain if r["gain"] is None else r["gain"]
            factor = design.settle_factor if r["settle_factor"] is None else r["settle_factor"]
        else:  # no design to repeat: the same loop gain g·K, the same settle factor
            gain, factor = self.gain * self.plant_gain / k, self.settle_factor
        gain = min(gain, MAX_TOOL_FACE_GAIN)
        old_wait = self.wait_s
        self.plant_gain, self.dead_time_s, self.time_constant_s = k, td, tau
        self.gain, self.settle_factor = float(gain), float(factor)
        if design is not None:  # the shaped orienting move is not designed: it stays
            self.design = self._with_orient(design)
        self.retunes += 1
        s = self._s
        if s["mode"] == _IDLE:
            if math.isfinite(s["settle_time"]):  # the wait after the last move, new model
                s["settle_time"] += self.wait_s - old_wait
            s["sample_valid"] = 0.0  # decide on the next new sample

    def _design_state(self) -> dict[str, float]:
        return {"plant_gain": self.plant_gain, "dead_time_s": self.dead_time_s,
                "time_constant_s": self.time_constant_s, "gain": self.gain,
                "settle_factor": self.settle_factor, "retunes": float(self.retunes)}

    @property
    def wait_s(self) -> float:
        """Wait after a move before MWD samples are trusted again [s] (predictor: 0)."""
        if self.predictor:
            return 0.0
        return self.dead_time_s + self.settle_factor * self.time_constant_s

    def response_fraction(self, elapsed_s: float) -> float:
        """FOPDT unit-step response of the model ``elapsed_s`` after a move [-]."""
        t = elapsed_s - self.dead_time_s
        if t <= 0.0:
            return 0.0
        if self.time_constant_s <= 0.0:
            return 1.0
        return 1.0 - math.exp(-t / self.time_constant_s)

    def predicted_tool_face_deg(self) -> float:
        """The MWD value plus what past moves will still add (predictor), else the MWD
        value [deg, not wrapped]; forgets moves complete at the sample time."""
        s = self._s
        if not self.predictor:
            return s["mwd"]
        keep, pending_deg = [], 0.0
        for t_i, angle in self._pending:
            left = 1.0 - self.response_fraction(s["sample_time"] - t_i)
            if left > 1e-6:
                keep.append([t_i, angle])
                pending_deg += math.degrees(angle) * left
        self._pending = keep
        return s["mwd"] + self.plant_gain * pending_deg + self.reactive_pending_deg()

    def reactive_pending_deg(self) -> float:
        """What the reactive torque will still turn the tool face after the MWD sample (the
        predictor's feedforward) [deg]: ``K_r·ΔP_now − r(t_s)``, the reactive model's final
        value for the ΔP measured now less its value at the sample time; 0 when off."""
        s = self._s
        if not self.predictor or self.reactive_gain_deg_per_pa == 0.0 or math.isnan(
                s["reactive_input"]):
            return 0.0
        return (self.reactive_gain_deg_per_pa * s["reactive_input"]
                - self._reactive_at(s["sample_time"]))

    def _reactive_at(self, t_s: float) -> float:
        """The reactive model's walk at time ``t_s`` [deg] (linear between kept points)."""
        h = self._reactive_history
        if not h or t_s >= h[-1][0]:
            return self._s["reactive"]
        if t_s <= h[0][0]:
            return h[0][1]
        for (t0, r0), (t1, r1) in zip(h[:-1], h[1:], strict=True):
            if t0 <= t_s <= t1:
                return r0 + (r1 - r0) * (t_s - t0) / (t1 - t0) if t1 > t0 else r1
        return self._s["reactive"]

    def _advance_reactive(self, differential_pa: float, dt: float) -> None:
        """The reactive model, a first-order lag of τ on ``K_r·ΔP`` (no dead time: the
        torque acts beside the tool face); kept every 0.1 s for :attr:`mwd_latency_s`."""
        s = self._s
        if self.reactive_gain_deg_per_pa == 0.0 or math.isnan(differential_pa):
            return
        s["reactive_input"] = differential_pa
        final = self.reactive_gain_deg_per_pa * differential_pa
        tau = self.time_constant_s
        s["reactive"] = final if tau <= 0.0 else (
            final + (s["reactive"] - final) * math.exp(-dt / tau))
        h = self._reactive_history
        if not h or s["clock"] - h[-1][0] >= _REACTIVE_KEEP_S - 1e-9:
            h.append([s["clock"], s["reactive"]])
        horizon = s["clock"] - self.mwd_latency_s - 2.0 * _REACTIVE_KEEP_S
        while len(h) > 2 and h[1][0] < horizon:
            h.pop(0)

    def release_twist(self) -> None:
        """The string's torque was released (a connection in the slips): the reactive model
        restarts from no twist, no ΔP."""
        self._s.update(self._no_reactive())
        self._reactive_history = []

    @property
    def moving(self) -> bool:
        """True while a top-drive move (profile or settling) is under way."""
        return self._s["mode"] != _IDLE

    @property
    def orienting(self) -> bool:
        """True from the start of a shaped orienting move to the end of its counter-move."""
        return self._s["orient"] != _ORIENT_NONE

    def reset(self) -> None:
        """Idle, no MWD sample seen, clock 0."""
        self._s: dict[str, float] = {
            "mode": _IDLE,
            "clock": 0.0,
            "mwd": math.nan,
            "sample_valid": 0.0,
            "sample_time": -math.inf,
            "target": 0.0,
            "ref": 0.0,
            "theta_prev": math.nan,
            "move_theta0": 0.0,
            "direction": 0.0,
            "command": 0.0,
            "settle_time": -math.inf,
            "move_start": 0.0,
            "still_time": 0.0,
            "corrections": 0.0,
            "moves": 0.0,
            **self._no_orient(),
            **self._no_orient_history(),
            **self._no_reactive(),
        }
        self._pending: list[list[float]] = []
        self._reactive_history: list[list[float]] = []

    @staticmethod
    def _no_reactive() -> dict[str, float]:
        """No reactive twist modelled, no ΔP seen."""
        return {"reactive": 0.0, "reactive_input": math.nan}

    @staticmethod
    def _no_orient() -> dict[str, float]:
        """No shaped sequence under way."""
        return {"orient": _ORIENT_NONE, "orient_delay": 0.0, "orient_time": math.nan,
                "orient_angle": 0.0, "orient_mid": math.nan}

    @staticmethod
    def _no_orient_history() -> dict[str, float]:
        """No shaped sequence so far (the set point and end of the last one)."""
        return {"orient_sp": math.nan, "orient_end": -math.inf}

    def _may_shape(self, sp: float) -> bool:
        """Not the residual of the last shaped sequence: a new set point (by more than the
        deadband), control switched on since, or that sequence is :attr:`memory_s` old."""
        s = self._s
        return (math.isnan(s["orient_sp"])
                or abs(wrap_angle_deg(sp - s["orient_sp"])) > self.deadband_deg
                or s["clock"] - s["orient_end"] > self.memory_s)

    def _move_time_s(self, angle_rad: float) -> float:
        """Duration of this controller's speed profile turning ``angle_rad`` [s]."""
        from drillsim.control.toolface_design import move_time_s

        return move_time_s(math.degrees(angle_rad), self.max_speed / RPM,
                           self.acceleration / RPM)

    def orient_delay_s(self, move_rad: float) -> float:
        """Time from move 1's midpoint to the counter-move's of a shaped orienting move of
        ``move_rad`` (move 1) [s]; 0: not shaped (off, wait law, τ = 0 or too short)."""
        a, tau = self.orient_overdrive, self.time_constant_s
        if not self.predictor or a <= 1.0 or tau <= 0.0:
            return 0.0
        delay = tau * math.log(a / (a - 1.0))
        return delay if delay >= self._move_time_s(move_rad) + _STILL_TIME_S else 0.0

    def _end_move(self, theta: float) -> float:
        s = self._s
        if self.predictor and s["mode"] != _IDLE:
            self._pending.append([0.5 * (s["move_start"] + s["clock"]),
                                  theta - s["move_theta0"]])
        if s["orient"] == _ORIENT_MOVE and s["mode"] != _IDLE:  # schedule the counter-move
            a = self.orient_overdrive
            angle = -(a - 1.0) / a * (theta - s["move_theta0"])
            if abs(angle) > self.angle_tolerance:
                mid = s["orient_mid"]
                if math.isnan(mid):  # the profile never ended (timeout): its midpoint so far
                    mid = 0.5 * (s["move_start"] + s["clock"])
                s["orient"], s["orient_angle"] = _ORIENT_WAIT, angle
                s["orient_time"] = mid + s["orient_delay"] - 0.5 * self._move_time_s(angle)
            else:  # nothing to turn back: the sequence ends with move 1
                s.update(self._no_orient())
                s["orient_end"] = s["clock"]
        elif s["orient"] == _ORIENT_COUNTER:
            s.update(self._no_orient())
            s["orient_end"] = s["clock"]
        s["mode"] = _IDLE
        s["command"] = 0.0
        s["settle_time"] = s["clock"] + self.wait_s
        s["sample_valid"] = 0.0
        return 0.0

    def _begin_move(self, theta: float, angle: float) -> None:
        """Start a move of ``angle`` [rad] from the measured angle ``theta`` [rad]."""
        s = self._s
        s["target"] = theta + angle
        s["move_theta0"] = theta
        s["moves"] += 1.0
        s["move_start"] = s["clock"]
        s["corrections"] = 0.0
        s["sample_valid"] = 0.0
        s["settle_time"] = math.inf
        self._start_profile(theta)

    def _start_profile(self, theta: float) -> None:
        s = self._s
        s["mode"] = _PROFILE
        s["ref"] = theta
        s["direction"] = 1.0 if s["target"] >= theta else -1.0
        s["command"] = 0.0

    def _profile(self, dt: float) -> float:
        """Next speed command; advances the integrated reference angle ``ref``."""
        s = self._s
        remaining = (s["target"] - s["ref"]) * s["direction"]
        speed = min(
            self.max_speed,
            math.sqrt(2.0 * self.acceleration * max(remaining, 0.0)),
            abs(s["command"]) + self.acceleration * dt,
        )
        speed = max(speed, self.min_speed)
        if dt <= 0.0:
            return s["command"]
        if speed * dt >= remaining:  # last step: land the integral on the target
            speed = max(remaining, 0.0) / dt
            s["ref"] = s["target"]
            s["mode"] = _SETTLE
            s["still_time"] = 0.0
        else:
            s["ref"] += s["direction"] * speed * dt
        s["command"] = s["direction"] * speed
        return s["command"]

    def step(
        self,
        tool_face_setpoint_deg: float,
        tool_face_mwd_deg: float,
        top_drive_angle_rad: float,
        dt_s: float,
        new_sample: bool | None = None,
        active: bool = True,
        motor_differential_pa: float = math.nan,
    ) -> float:
        """Advance by ``dt_s`` [s]; return the top-drive speed set point [rad/s, clockwise +].

        ``new_sample``: True when the MWD value is a new sample (None: detect a change of
        value). ``active``: False = no tool-face control, the set point's value is ignored
        (the ports' "off"; a NaN set point means the same). Angles: set point and MWD [deg],
        top drive [rad, unwrapped].
        """
        s = self._s
        dt = _dt(dt_s)
        theta = _finite(top_drive_angle_rad, "top_drive_angle_rad")
        sp = float(tool_face_setpoint_deg) if active else math.nan
        mwd = float(tool_face_mwd_deg)
        if math.isinf(sp) or math.isinf(mwd):
            raise DrillsimError("tool faces must be finite or NaN", where="tool_face")
        dp = float(motor_differential_pa)
        if math.isinf(dp):
            raise DrillsimError("the motor differential pressure must be finite or NaN",
                                where="motor_differential_pressure")
        s["clock"] += dt
        self._advance_reactive(dp, dt)
        theta_prev = theta if math.isnan(s["theta_prev"]) else s["theta_prev"]
        s["theta_prev"] = theta

        # 1. MWD bookkeeping: a new sample, and does it reflect the settled state?
        if not math.isnan(mwd):
            if new_sample is None:
                is_new = math.isnan(s["mwd"]) or mwd != s["mwd"]
            else:
                is_new = bool(new_sample)
            if is_new:
                s["mwd"] = mwd
                taken = s["clock"] - self.mwd_latency_s
                s["sample_time"] = taken
                settled = s["mode"] == _IDLE and taken >= s["settle_time"] - 1e-9
                s["sample_valid"] = 1.0 if settled else 0.0

        # 2. No set point: no control (a shaped orienting move is abandoned).
        if math.isnan(sp):
            s["orient_sp"] = math.nan  # control off: the next orienting move is a new one
            if s["orient"] != _ORIENT_NONE:
                s.update(self._no_orient())
            return self._end_move(theta) if self.moving else 0.0

        # 3. Idle: act on a trusted sample (or, in a shaped move, turn the counter-move).
        if s["mode"] == _IDLE and s["orient"] == _ORIENT_WAIT:
            if s["clock"] < s["orient_time"] - 1e-9:
                return 0.0  # no MWD decision while the sequence is under way
            s["orient"] = _ORIENT_COUNTER
            self._begin_move(theta, s["orient_angle"])
        elif s["mode"] == _IDLE:
            if not (s["sample_valid"] and not math.isnan(s["mwd"])):
                return 0.0
            e = wrap_angle_deg(sp - self.predicted_tool_face_deg())
            if abs(e) <= self.deadband_deg:
                return 0.0
            move = self.gain * e * DEG
            if abs(e) > self.orient_threshold_deg and self._may_shape(sp):
                delay = self.orient_delay_s(self.orient_overdrive * move)
                if delay > 0.0:  # shaped: move 1 overdriven, the counter-move later
                    s.update(self._no_orient())
                    s["orient"], s["orient_delay"] = _ORIENT_MOVE, delay
                    s["orient_sp"] = sp
                    move *= self.orient_overdrive
            self._begin_move(theta, move)

        if s["clock"] - s["move_start"] > self.move_timeout_s:
            return self._end_move(theta)

        # 4. Profile.
        if s["mode"] == _PROFILE:
            command = self._profile(dt)
            if s["mode"] == _SETTLE and s["orient"] == _ORIENT_MOVE and math.isnan(
                    s["orient_mid"]):  # move 1's profile has landed: its midpoint
                s["orient_mid"] = 0.5 * (s["move_start"] + s["clock"])
            return command

        # 5. Settle: command 0 until the top drive is still, then check the measured angle.
        s["command"] = 0.0
        speed = abs(theta - theta_prev) / dt if dt > 0.0 else 0.0
        s["still_time"] = s["still_time"] + dt if speed < self.settled_speed else 0.0
        if s["still_time"] < _STILL_TIME_S:
            return 0.0
        miss = abs(s["target"] - theta)
        if miss <= self.angle_tolerance or s["corrections"] >= self.max_corrections:
            return self._end_move(theta)
        s["corrections"] += 1.0
        self._start_profile(theta)
        return self._profile(dt)

    def get_state(self) -> dict[str, Any]:
        """The full internal state: floats (may hold NaN/inf), ``pending`` (a list) and
        ``design`` (the active model and law, a dict of floats)."""
        return {**self._s, "pending": [list(m) for m in self._pending],
                "reactive_history": [list(m) for m in self._reactive_history],
                "design": self._design_state()}

    def set_state(self, state: Mapping[str, float]) -> None:
        """Restore a state from :meth:`get_state`."""
        missing = set(self._KEYS) - set(state)
        if missing:
            raise DrillsimError(
                f"state lacks {sorted(missing)}", where="ToolFaceController.set_state"
            )
        design = state.get("design")
        if design is not None:  # the model and law active when the state was taken
            d = {k: float(design[k]) for k in ("plant_gain", "dead_time_s", "time_constant_s",
                                               "gain", "settle_factor")}
            if d != {k: v for k, v in self._design_state().items() if k != "retunes"}:
                self.design = None  # margins of that design not known here
            self.plant_gain, self.dead_time_s = d["plant_gain"], d["dead_time_s"]
            self.time_constant_s, self.gain = d["time_constant_s"], d["gain"]
            self.settle_factor = d["settle_factor"]
            self.retunes = int(design.get("retunes", 0))
        self._s = {k: float(state[k]) for k in self._KEYS}
        blank = {**self._no_orient(), **self._no_orient_history(), **self._no_reactive()}
        self._s.update({k: float(state.get(k, v)) for k, v in blank.items()})
        self._pending = [[float(t), float(a)] for t, a in state.get("pending", [])]
        self._reactive_history = [[float(t), float(r)]
                                  for t, r in state.get("reactive_history", [])]
