"""ToolFaceController.fmu: sampled tool-face controller (docs/bring_your_own_controller.md), the
law of ``drillsim.control.blocks.ToolFaceController``.

Inputs ``tool_face_setpoint`` [deg], ``tool_face_active`` (Boolean, default true; false = no
tool-face control, the set point's value is ignored: the Schedule's "off"), ``tool_face_mwd``
[deg, the late, sampled MWD value], ``top_drive_angle`` [rad, unwrapped]; output
``top_drive_speed_setpoint`` [rad/s] (0 when no move is under way) and ``moving``. No output
is ever NaN. For masters that still send NaN, a NaN set point also means "off" and a NaN MWD
value "no sample yet".

A new MWD sample is recognised by a change of value (the controller has no separate
"new sample" port). The output starts at 0: the first doStep is the first decision, so
placeholder inputs of a master during initialization are not taken for an MWD sample.
Parameters are SI (speeds rad/s, angles deg as the tool face); see the class docstring of
``drillsim.control.blocks.ToolFaceController`` for their meaning. At initialization the gain and
the wait are designed from the FOPDT model (``plant_gain``, ``dead_time``,
``time_constant``), the MWD timing and ``phase_margin`` by
``drillsim.control.toolface_design.design_tool_face``; ``gain`` / ``settle_factor`` left at 0 take
the designed values (and read back as them), a positive value overrides the design.
``predictor`` picks the law: the Smith predictor (default) or move and wait.
``orient_overdrive`` (A, default 1 = off) and ``orient_threshold`` [deg] give the predictor law
its shaped orienting move (an error above the threshold: A·gain·error now, a counter-move of
(A−1)/A of it τ·ln(A/(A−1)) later; no decision in between; the wait law ignores them).
``reactive_gain`` [deg/Pa] (default 0 = off) with the input ``motor_differential_pressure``
[Pa, the DrillString's output] gives the predictor law its reactive-torque feedforward (the
tool-face turn the measured ΔP is still to bring, a first-order lag of ``time_constant``).

Retune inputs ``plant_gain_in`` [-], ``dead_time_in`` [s], ``time_constant_in`` [s] (e.g. from
ToolFaceTuner.fmu's ``plant_gain``, ``dead_time``, ``time_constant``): 0 (their start value) means
"not connected: keep the parameter's value". At each doStep, when a connected (positive) value
differs from the active model by more than ``retune_tolerance`` (relative), the law is redesigned
for it (``ToolFaceController.retune``: bumplessly, with the MWD timing and phase margin above; a
``gain`` / ``settle_factor`` set by hand stays) before the step; the output ``retunes`` counts
redesigns. A negative or non-finite retune input, or a model no design reaches the phase margin
for, is not an error: it is logged as a warning (once per distinct message) and the active
design stays. With the three inputs left at 0 the block is the law of the parameters, exactly.
"""

from __future__ import annotations

from typing import Any

import drillsim_fmu_common as common
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer

_RPM = 0.10471975511965977  # rad/s per rpm (SI default values below only)

INPUTS = (
    ("tool_face_setpoint", "deg", "tool-face set point (ignored while tool_face_active is "
                                  "false)"),
    ("tool_face_mwd", "deg", "tool face reported by the MWD"),
    ("top_drive_angle", "rad", "measured top-drive angle, unwrapped"),
    ("motor_differential_pressure", "Pa", "motor differential pressure (the reactive-torque "
                                          "feedforward; unused while reactive_gain is 0)"),
)
NAN_OK = ("tool_face_setpoint", "tool_face_mwd")
# retune input -> (keyword of ToolFaceController.retune, attribute of the law)
RETUNE_INPUTS = (
    ("plant_gain_in", "1", "plant gain K to redesign for (0: not connected)"),
    ("dead_time_in", "s", "dead time T_d to redesign for (0: not connected)"),
    ("time_constant_in", "s", "time constant tau to redesign for (0: not connected)"),
)
RETUNE_ATTRS = ("plant_gain", "dead_time_s", "time_constant_s")
OUTPUT = ("top_drive_speed_setpoint", "rad/s", "top-drive speed set point for the move")
# name, unit, default (SI), keyword of drillsim.control.blocks.ToolFaceController, its unit factor
PARAMETERS = (
    ("dead_time", "s", 2.0, "dead_time_s", 1.0, "dead time from top drive to tool face"),
    ("time_constant", "s", 8.0, "time_constant_s", 1.0, "time constant top drive -> tool face"),
    ("plant_gain", "1", 1.0, "plant_gain", 1.0,
     "tool-face deg per deg of top-drive turn once settled (K of the FOPDT model)"),
    ("phase_margin", "deg", 60.0, "phase_margin_deg", 1.0,
     "phase margin the gain and wait are designed for"),
    ("mwd_update_period", "s", 20.0, "mwd_period_s", 1.0, "MWD tool-face update period"),
    ("gain", "1", 0.0, "gain", 1.0,
     "fraction of the tool-face error turned per move, (0, 10]; 0: designed"),
    ("deadband", "deg", 5.0, "deadband_deg", 1.0, "tool-face error left alone"),
    ("max_speed", "rad/s", 10 * _RPM, "max_speed_rpm", _RPM, "top-drive speed limit of a move"),
    ("acceleration", "rad/s2", 10 * _RPM, "acceleration_rpm_per_s", _RPM,
     "top-drive acceleration of a move"),
    ("min_speed", "rad/s", 0.5 * _RPM, "min_speed_rpm", _RPM, "lowest commanded move speed"),
    ("angle_tolerance", "deg", 1.0, "angle_tolerance_deg", 1.0,
     "top-drive angle miss that triggers a correction"),
    ("settled_speed", "rad/s", 0.1 * _RPM, "settled_speed_rpm", _RPM,
     "top-drive speed below which it counts as stopped"),
    ("move_timeout", "s", 60.0, "move_timeout_s", 1.0, "a move is abandoned after this long"),
    ("settle_factor", "1", 0.0, "settle_factor", 1.0,
     "wait dead_time + settle_factor * time_constant after a move; 0: designed"),
    ("mwd_latency", "s", 5.0, "mwd_latency_s", 1.0, "MWD latency (sample time = arrival - it)"),
    ("orient_overdrive", "1", 1.0, "orient_overdrive", 1.0,
     "shaped orienting move (predictor law): move 1 turns overdrive * gain * error, a "
     "counter-move tau*ln(A/(A-1)) later turns back (A-1)/A of it; >= 1, 1: off"),
    ("orient_threshold", "deg", 30.0, "orient_threshold_deg", 1.0,
     "tool-face error above which the orienting move is shaped"),
    ("reactive_gain", "deg/Pa", 0.0, "reactive_gain_deg_per_pa", 1.0,
     "reactive-torque feedforward (predictor law): tool-face turn per Pa of motor "
     "differential pressure once settled, negative (left); 0: off"),
)
#: relative change of a retune input that redesigns the law
RETUNE_TOLERANCE = ("retune_tolerance", "1", 0.01,
                    "relative change of a connected retune input that redesigns the law")
ACTIVE = ("tool_face_active", "tool-face control on (false: the set point is ignored, no "
          "moves)")
STATE_VALUES = (tuple(n for n, _, _ in INPUTS) + tuple(n for n, _, _ in RETUNE_INPUTS)
                + (ACTIVE[0], OUTPUT[0], "moving", "retunes"))


class ToolFaceController(common.SlaveBasics, Fmi2Slave):
    author = "drillsim"
    description = ("Tool-face controller (Smith predictor or move and wait): tool-face set "
                   "point and MWD tool face -> top-drive speed set point "
                   "(drillsim.control.blocks)")

    UNITS: dict[str, str] = {
        **{n: u for n, u, _ in INPUTS}, OUTPUT[0]: OUTPUT[1],
        **{p[0]: p[1] for p in PARAMETERS}, **{n: u for n, u, _ in RETUNE_INPUTS},
        RETUNE_TOLERANCE[0]: RETUNE_TOLERANCE[1],
    }

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        defaults = self.begin_block("ToolFaceController", INPUTS, PARAMETERS + (RETUNE_TOLERANCE,))
        common.add_inputs(self, RETUNE_INPUTS)  # start 0: not connected
        self._hand: dict[str, float | None] = {"gain": None, "settle_factor": None}
        self._logged = ""
        self.tool_face_active = True
        self.register_variable(Boolean(ACTIVE[0], causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete,
                                       description=ACTIVE[1]))
        self.max_corrections = int(defaults.get("max_corrections", 2))
        self.register_variable(Integer("max_corrections", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="corrective moves after a move, at most"))
        self.predictor = bool(defaults.get("predictor", True))
        self.register_variable(Boolean("predictor", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="Smith predictor on the FOPDT model (true) "
                                       "or move and wait (false)"))
        self.top_drive_speed_setpoint = 0.0
        common.add_outputs(self, [OUTPUT])  # keeps the value set just above
        self.moving = False
        self.register_variable(Boolean("moving", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact,
                                       description="a top-drive move is under way"))
        self.retunes = 0
        self.register_variable(Integer("retunes", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact,
                                       description="redesigns for the retune inputs so far"))

    def exit_initialization_mode(self) -> None:
        common.initialize(self, "ToolFaceController", self._initialize)

    def _initialize(self) -> None:
        from drillsim.control.blocks import ToolFaceController as Law

        self._ctrl = None
        from drillsim.control.toolface_design import FopdtPlant, design_tool_face

        kwargs = {key: float(getattr(self, name)) / factor
                  for name, _, _, key, factor, _ in PARAMETERS}
        try:
            tol = float(self.retune_tolerance)
            if not (tol >= 0.0 and tol < float("inf")):
                raise common.FmuError(f"parameter retune_tolerance must be >= 0 and finite, "
                                      f"got {tol!r}")
            plant = FopdtPlant(kwargs.pop("dead_time_s"), kwargs.pop("time_constant_s"),
                               kwargs.pop("plant_gain"))
            design = design_tool_face(plant, mwd_period_s=kwargs.pop("mwd_period_s"),
                                      mwd_latency_s=kwargs["mwd_latency_s"],
                                      phase_margin_deg=kwargs.pop("phase_margin_deg"),
                                      law="predictor" if self.predictor else "wait")
            gain, factor = kwargs.pop("gain"), kwargs.pop("settle_factor")
            # set by hand (> 0), else as designed: now and after every retune
            self._hand = {"gain": gain if gain > 0.0 else None,
                          "settle_factor": factor if factor > 0.0 else None}
            ctrl = Law.from_design(design, max_corrections=int(self.max_corrections),
                                   **self._hand, **kwargs)
            self.gain, self.settle_factor = ctrl.gain, ctrl.settle_factor
        except ValueError as exc:
            raise common.FmuError(f"parameters: {exc} (FMU parameters are SI: speeds in rad/s; "
                                  "the message may use the law's rpm/deg keyword)") from None
        self._ctrl = ctrl
        self._logged = ""
        self.top_drive_speed_setpoint = 0.0
        self.moving = False
        self.retunes = 0

    def do_step(self, current_time: float, step_size: float) -> bool:
        return common.step(self, current_time, step_size, self._advance)

    def _advance(self, current_time: float, step_size: float) -> None:
        common.finite_inputs(((n, getattr(self, n)) for n, _, _ in INPUTS), allow_nan=NAN_OK)
        state = self._maybe_retune(current_time)
        try:
            self.top_drive_speed_setpoint = self._ctrl.step(
                float(self.tool_face_setpoint), float(self.tool_face_mwd),
                float(self.top_drive_angle), step_size, active=bool(self.tool_face_active),
                motor_differential_pa=float(self.motor_differential_pressure))
        except Exception:
            if state is not None:  # a refused step changes nothing, the retune neither
                self._ctrl.set_state(state)
            raise
        self.moving = bool(self._ctrl.moving)
        self.retunes = int(self._ctrl.retunes)

    def _maybe_retune(self, current_time: float) -> dict[str, Any] | None:
        """Redesign when a connected retune input moved beyond the tolerance; returns the
        law's state from before the redesign (None: nothing changed)."""
        from drillsim.errors import DrillsimError

        wanted, problems, differs = [], [], False
        tol = float(self.retune_tolerance)
        for (name, _, _), attr in zip(RETUNE_INPUTS, RETUNE_ATTRS, strict=True):
            v, active = float(getattr(self, name)), float(getattr(self._ctrl, attr))
            if not (v >= 0.0 and v < float("inf")):
                problems.append(f"input {name} = {v!r} ignored (must be > 0, or 0: not "
                                "connected)")
                v = 0.0
            wanted.append(v if v > 0.0 else active)
            differs = differs or (v > 0.0 and abs(v - active) > tol * abs(active))
        state = None
        if differs:
            state = self._ctrl.get_state()
            try:
                self._ctrl.retune(*wanted)
            except DrillsimError as exc:
                state = None
                problems.append(f"no redesign for K {wanted[0]:g}, T_d {wanted[1]:g} s, "
                                f"tau {wanted[2]:g} s ({exc}); the active design stays")
        message = "; ".join(problems)
        if message and message != self._logged:  # a new problem: say it once
            self._logged = message
            self.log(f"t = {current_time:g} s: {message}".replace("%", "%%"),
                     Fmi2Status.warning)
        return state

    def _get_fmu_state(self) -> dict[str, Any]:
        inner = None
        if self._ready:
            inner = {"law": self._ctrl.get_state(), "logged": self._logged}
        return common.capture(self, STATE_VALUES, inner)

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        def restore_inner(inner: dict[str, Any]) -> None:
            self._ctrl.set_state(inner["law"])
            self._logged = str(inner["logged"])

        common.restore(self, state, restore_inner)
