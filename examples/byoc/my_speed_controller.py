"""AcmeTopDriveSpeed: a top-drive speed controller FMU, written from scratch with pythonfmu.

This is the "bring your own controller" teaching example (docs/bring_your_own_controller.md).
It replaces drillsim's ``TopDrivePI`` block in a co-simulation and knows nothing about
drillsim: it imports only pythonfmu and the standard library and talks to the drill string
through the three ports of the TopDrivePI contract (docs/bring_your_own_controller.md):

    input   top_drive_speed_setpoint  [rad/s]  wanted top-drive speed (clockwise +)
    input   top_drive_speed           [rad/s]  measured top-drive speed (clockwise +)
    output  top_drive_torque          [N.m]    motor torque to apply (clockwise +)

The law is a two-degree-of-freedom PID ("ISA form" with set-point weighting), different
from drillsim's plain PI:

    u = kp * (b * r - y)                         proportional on a *weighted* set point
      + (kp / ti) * integral(r - y) dt           integral on the full error
      + D,   tf * dD/dt + D = -kp * td * dy/dt   derivative on the measurement, filtered
                                                 (tf = td / derivative_filter)
    torque = clip(u, -torque_limit, +torque_limit)

- Set-point weighting (0 <= b <= 1): with b < 1 a set-point step kicks the torque by only
  b * kp * step instead of kp * step, so the top drive overshoots less; the integral still
  removes every steady error, so the speed settles on the set point whatever b is.
- The derivative acts on the measured speed, never on the set point (no derivative kick),
  and is low-pass filtered. ``td = 0`` (the default) switches it off: a PI.
- Anti-windup by back-calculation: while the torque sits at its limit, the integral is
  pulled back at the rate (torque - u) / tracking_time, so it does not wind up.

Discretisation: each doStep(t, h) reads the inputs present now, computes the torque that the
master applies over the next step, and then integrates the integral term over h (forward
Euler, the textbook form of Astrom and Hagglund). The filtered derivative uses backward Euler,
which is stable for any h.

Build it (this writes AcmeTopDriveSpeed.fmu, named after the class):

    pythonfmu build -f examples/byoc/my_speed_controller.py -d build/byoc

Units: pythonfmu's ``Real`` takes no ``unit`` argument, so a pythonfmu FMU has none unless
you add them. Units are optional for a replacement controller; drillsim's master compares
the units of the two ends of a connection only when both declare one, and then they must be
spelled exactly alike (drillsim's FMUs use "rad/s" and "N.m"). This example shows how to
declare them anyway: ``to_xml`` (which pythonfmu calls at build time to write
modelDescription.xml) is extended to add ``unit`` attributes and a <UnitDefinitions> block.
Set DECLARE_UNITS = False to build the same FMU without units.

Dependencies: the torque is computed in doStep and held until the next one, so it does not
depend on the inputs set at the same communication point. ``to_xml`` says so in
<ModelStructure> (``dependencies=""``); without it FMI means "depends on every input" and a
master that checks (OMSimulator) reports an algebraic loop through the drill string.
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

# ----------------------------------------------------------------------------- units
# Optional. When True, modelDescription.xml gets a unit on every variable below.
DECLARE_UNITS = True

#: variable -> unit. Spell units as the plant does ("rad/s", "N.m"): the master compares
#: them as strings. Variables not listed (the dimensionless ones) get no unit.
UNITS = {
    "top_drive_speed_setpoint": "rad/s",
    "top_drive_speed": "rad/s",
    "top_drive_torque": "N.m",
    "kp": "N.m.s/rad",
    "ti": "s",
    "td": "s",
    "tracking_time": "s",
    "torque_limit": "N.m",
}

RPM = 2.0 * math.pi / 60.0  # 1 rpm in rad/s
FOOT_POUND = 1.3558179483314004  # 1 ft.lbf in N.m

#: unit -> (SI base-unit exponents, {display unit: factor}); display value = factor * value.
UNIT_DEFINITIONS = {
    "rad/s": ({"rad": 1, "s": -1}, {"rpm": 1.0 / RPM}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {"ft.lbf": 1.0 / FOOT_POUND}),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, {}),
    "s": ({"s": 1}, {}),
}


def add_units(root: Element, units: dict[str, str]) -> Element:
    """Put ``unit`` (and a display unit) on the Real variables named in ``units`` and add a
    <UnitDefinitions> block, in the place the FMI 2.0 schema wants it (right after
    <CoSimulation>)."""
    used = []
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        unit = units.get(sv.get("name", ""))
        if real is None or unit is None:
            continue
        real.set("unit", unit)
        display = UNIT_DEFINITIONS[unit][1]
        if display:
            real.set("displayUnit", next(iter(display)))
        if unit not in used:
            used.append(unit)
    definitions = Element("UnitDefinitions")
    for unit in used:
        exponents, display = UNIT_DEFINITIONS[unit]
        u = SubElement(definitions, "Unit", {"name": unit})
        SubElement(u, "BaseUnit", {k: str(v) for k, v in exponents.items()})
        for name, factor in display.items():
            SubElement(u, "DisplayUnit", {"name": name, "factor": repr(factor)})
    position = [child.tag for child in root].index("CoSimulation") + 1
    root.insert(position, definitions)
    return root


# ----------------------------------------------------------------------------- the slave
# pythonfmu finds the slave class by reading this file: keep the line "class X(Fmi2Slave):"
# literally. The class name becomes the FMU's model identifier and file name. Give it (and
# this file) a name no other pythonfmu FMU uses: two pythonfmu FMUs with the same module
# name collide when they run in one process.


class AcmeTopDriveSpeed(Fmi2Slave):
    author = "Acme Drilling Controls (drillsim teaching example)"
    description = ("Top-drive speed 2-DOF PID: set-point weighting, filtered derivative on "
                   "the measurement, back-calculation anti-windup")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)

        # Inputs: the master sets them before every doStep.
        self.top_drive_speed_setpoint = 0.0
        self.top_drive_speed = 0.0
        self.register_variable(Real("top_drive_speed_setpoint", causality=Fmi2Causality.input,
                                    description="top-drive speed set point, clockwise +"))
        self.register_variable(Real("top_drive_speed", causality=Fmi2Causality.input,
                                    description="measured top-drive speed, clockwise +"))

        # Output: initial="exact" (the value after initialization is meaningful; fmpy's
        # validator asks for it).
        self.top_drive_torque = 0.0
        self.register_variable(Real("top_drive_torque", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact,
                                    description="top-drive motor torque, clockwise +"))

        # Parameters: set by the master before initialization (the SSP's values, or
        # drillsim cosim --set COMP.VAR=VALUE). kp, ti and torque_limit have the names of
        # drillsim's TopDrivePI, so the gains the SSP carries for it are applied here too.
        # The defaults below are only used when nobody sets them.
        parameters = (
            ("kp", 5.3e3, "proportional gain [N.m per rad/s]"),
            ("ti", 0.8, "integral time [s] (> 0)"),
            ("torque_limit", 5.4e4, "symmetric top-drive torque limit [N.m] (> 0)"),
            ("setpoint_weight", 0.5, "set-point weight b of the proportional term, 0..1"),
            ("td", 0.0, "derivative time [s]; 0 switches the derivative off"),
            ("derivative_filter", 10.0, "derivative filter N: filter time td / N (> 0)"),
            ("tracking_time", 0.0, "anti-windup tracking time [s]; 0 means ti"),
        )
        for name, value, text in parameters:
            setattr(self, name, value)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=text))

        # Internal state of the law (not FMI variables).
        self._integral = 0.0  # integral term [N.m]
        self._derivative = 0.0  # filtered derivative term [N.m]
        self._last_speed = 0.0  # measurement at the previous step [rad/s]
        self._failure = None  # why this instance refuses to step, if it does

    # ------------------------------------------------------------------ FMI calls

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        # no direct feedthrough: every output is computed in do_step and held
        for unknown in root.iterfind("ModelStructure/Outputs/Unknown"):
            unknown.set("dependencies", "")
        return add_units(root, UNITS) if DECLARE_UNITS else root

    def exit_initialization_mode(self):
        # The parameters are final now: check them once. An exception here would be
        # fmi2Fatal, so log an error instead and refuse every doStep afterwards (drillsim's
        # master reports the logged message and stops).
        self._failure = self._check_parameters()
        if self._failure:
            self.log(self._failure, Fmi2Status.error)
            return
        self._integral = 0.0
        self._derivative = 0.0
        self._last_speed = float(self.top_drive_speed)
        # The output right after initialization: the law with a step of 0 (no integration).
        self.top_drive_torque = self._control(0.0)

    def do_step(self, current_time, step_size):
        # Never raise out of do_step (pythonfmu turns an exception into fmi2Fatal and hides
        # the message). Log why, and return False: the master sees fmi2Discard.
        if self._failure:
            self.log(self._failure, Fmi2Status.error)
            return False
        r, y = self.top_drive_speed_setpoint, self.top_drive_speed
        if not (math.isfinite(r) and math.isfinite(y)):
            self.log(f"t = {current_time:g} s: input not finite (top_drive_speed_setpoint = "
                     f"{r!r}, top_drive_speed = {y!r})", Fmi2Status.error)
            return False
        try:
            self.top_drive_torque = self._control(step_size)
        except Exception as exc:  # a bug in the law: report it, do not crash the master
            self.log(f"t = {current_time:g} s: {type(exc).__name__}: {exc}", Fmi2Status.error)
            return False
        return True

    # ------------------------------------------------------------------ the law

    def _check_parameters(self):
        """A message naming the first bad parameter, or None."""
        checks = (
            ("kp", self.kp >= 0.0, ">= 0"),
            ("ti", self.ti > 0.0, "> 0"),
            ("torque_limit", self.torque_limit > 0.0, "> 0"),
            ("setpoint_weight", 0.0 <= self.setpoint_weight <= 1.0, "in [0, 1]"),
            ("td", self.td >= 0.0, ">= 0"),
            ("derivative_filter", self.derivative_filter > 0.0, "> 0"),
            ("tracking_time", self.tracking_time >= 0.0, ">= 0"),
        )
        for name, ok, rule in checks:
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                return f"parameter {name} = {value!r} must be finite and {rule}"
        return None

    def _control(self, h):
        """The torque to apply from now on; then advance the integral over ``h`` [s]."""
        r = float(self.top_drive_speed_setpoint)
        y = float(self.top_drive_speed)

        # Proportional term on the weighted set point.
        p = self.kp * (self.setpoint_weight * r - y)

        # Derivative term on the measurement through a first-order filter,
        # tf * dD/dt + D = -kp * td * dy/dt, discretised with backward Euler.
        if self.td > 0.0 and h > 0.0:
            tf = self.td / self.derivative_filter
            dy = y - self._last_speed
            self._derivative = (tf * self._derivative - self.kp * self.td * dy) / (tf + h)
        self._last_speed = y

        # Unlimited and limited torque.
        u = p + self._integral + self._derivative
        torque = min(max(u, -self.torque_limit), self.torque_limit)

        # Integral term (forward Euler) with back-calculation anti-windup: when the torque
        # is clipped, (torque - u) pulls the integral back toward what the limit allows.
        tracking_time = self.tracking_time if self.tracking_time > 0.0 else self.ti
        self._integral += h * (self.kp / self.ti * (r - y) + (torque - u) / tracking_time)
        return torque
