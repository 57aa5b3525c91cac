"""HoistPI.fmu: draw-works block-speed PI (docs/bring_your_own_controller.md), the law of
``drillsim.control.blocks.HoistPI``.

Inputs ``block_velocity_setpoint``, ``block_velocity`` [m/s, + downward]; output
``hook_load`` [N]; parameters ``kp`` [N·s/m], ``ti`` [s], ``hook_load_bias`` [N] (typically
the DrillString's ``static_hook_load``), ``max_hook_load`` [N]. Defaults: the gains tuned for
the build's default case (``drillsim.control.tuning.tune_rig``).

The autodriller's limits (``drillsim.control.blocks.DrillingLimits``) override the set point
first: inputs ``wob`` [N] and ``motor_differential_pressure`` [Pa] (the DrillString's outputs;
start 0, so unconnected they do nothing), parameters ``max_wob`` [N] and
``max_motor_differential_pressure`` [Pa] (0: that limit off), the limit loop's ``limit_kp``
[m/s per N] and ``limit_ti`` [s], and ``wob_per_pressure`` [N/Pa] (defaults: the build case's,
``drillsim.control.tuning.tune_limits``).

Each doStep(t, h) advances the controller by h with the inputs present at t and holds the
new output over the next step; right after initialization the output is the law evaluated
with dt = 0 (the bias plus the proportional term of the initial error).
"""

from __future__ import annotations

import math
from typing import Any

import drillsim_fmu_common as common
from pythonfmu import Fmi2Slave

INPUTS = (
    ("block_velocity_setpoint", "m/s", "block velocity set point, positive downward"),
    ("block_velocity", "m/s", "measured block velocity, positive downward"),
)
LIMIT_INPUTS = (
    ("wob", "N", "weight on bit (for the WOB limit)"),
    ("motor_differential_pressure", "Pa", "motor differential pressure (for the stall guard)"),
)
OUTPUT = ("hook_load", "N", "hook load to apply (upward)")
PARAMETERS = (
    ("kp", "N.s/m", 2.0e5, "proportional gain (hook load per block-speed error)"),
    ("ti", "s", 2.0, "integral time"),
    ("hook_load_bias", "N", 0.0, "hook load at zero error and integral (the static hook load)"),
    ("max_hook_load", "N", 4.4482216152605e6, "draw-works capacity (output limit)"),
    ("max_wob", "N", 0.0, "autodriller WOB limit on the set point (0: off)"),
    ("max_motor_differential_pressure", "Pa", 0.0,
     "autodriller motor differential-pressure limit, the stall guard (0: off)"),
    ("limit_kp", "m/s/N", 1.0e-6, "limit loop gain (block speed per N of WOB over the limit)"),
    ("limit_ti", "s", 20.0, "limit loop integral time"),
    ("wob_per_pressure", "N/Pa", 0.015, "WOB per Pa of motor differential pressure on bottom"),
)
STATE_VALUES = tuple(n for n, _, _ in INPUTS + LIMIT_INPUTS) + (OUTPUT[0],)


class HoistPI(common.SlaveBasics, Fmi2Slave):
    author = "drillsim"
    description = "Draw-works block-speed PI: block velocity -> hook load (drillsim.control.blocks)"

    UNITS: dict[str, str] = {
        **{n: u for n, u, _ in INPUTS + LIMIT_INPUTS}, OUTPUT[0]: OUTPUT[1],
        **{n: u for n, u, _, _ in PARAMETERS},
    }

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.begin_block("HoistPI", INPUTS + LIMIT_INPUTS, PARAMETERS)
        self.hook_load = float(self.hook_load_bias)
        common.add_outputs(self, [OUTPUT])  # keeps the value set just above

    def exit_initialization_mode(self) -> None:
        common.initialize(self, "HoistPI", self._initialize)

    def _initialize(self) -> None:
        from drillsim.control.blocks import DrillingLimits
        from drillsim.control.blocks import HoistPI as Law

        self._ctrl = None
        try:
            ctrl = Law(self.kp, self.ti, hook_load_bias_n=self.hook_load_bias,
                       max_hook_load_n=self.max_hook_load)
        except ValueError as exc:
            raise common.FmuError(f"parameters (kp, ti, hook_load_bias, max_hook_load): "
                                  f"{exc}") from None
        off = {"max_wob": float(self.max_wob),
               "max_motor_differential_pressure": float(self.max_motor_differential_pressure)}
        for name, value in off.items():
            if not value >= 0.0:
                raise common.FmuError(f"parameter {name} must be >= 0 (0: off), got {value!r}")
        try:
            self._limits = DrillingLimits(off["max_wob"] or math.inf,
                                          off["max_motor_differential_pressure"] or math.inf,
                                          self.limit_kp, self.limit_ti, self.wob_per_pressure)
        except ValueError as exc:
            raise common.FmuError(f"parameters (limit_kp, limit_ti, wob_per_pressure): "
                                  f"{exc}") from None
        self._ctrl = ctrl
        self._advance(0.0, 0.0)

    def do_step(self, current_time: float, step_size: float) -> bool:
        return common.step(self, current_time, step_size, self._advance)

    def _advance(self, current_time: float, step_size: float) -> None:
        common.finite_inputs((n, getattr(self, n)) for n, _, _ in INPUTS + LIMIT_INPUTS)
        v_cmd = self._limits.step(float(self.block_velocity_setpoint), float(self.wob),
                                  float(self.motor_differential_pressure), step_size)
        self.hook_load = self._ctrl.step(v_cmd, float(self.block_velocity), step_size)

    def _get_fmu_state(self) -> dict[str, Any]:
        inner = ({"pi": self._ctrl.get_state(), "limits": self._limits.get_state()}
                 if self._ready else None)
        return common.capture(self, STATE_VALUES, inner)

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        def apply(inner: dict[str, Any]) -> None:
            self._ctrl.set_state(inner["pi"])
            self._limits.set_state(inner["limits"])

        common.restore(self, state, apply)
