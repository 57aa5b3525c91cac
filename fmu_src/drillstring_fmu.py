"""DrillString.fmu: the drill-string simulator as an FMI 2.0 co-simulation slave (pythonfmu).

Contract: /work/shared/spec/INTERFACE.md §1. SI variables; the physics is
``drillsim.simulator.Simulation`` and the tool-face telemetry ``drillsim.telemetry``.

Parameters: ``case`` (a case TOML path — relative paths are tried against the working
directory — or the name of a bundled example), ``internal_step`` [s], ``mwd_update_period``
[s], ``mwd_latency`` [s], ``tool_face_offset`` [deg]. A parameter the master sets (or that
``resources/drillsim_fmu_defaults.json`` presets) wins; one left alone takes the case file's
value (``solver.dt_s``, ``mwd.update_period_s``, ``mwd.latency_s``,
``mwd.tool_face_offset_deg``) and reads back as that value after initialization.

The simulation is built in fmi2ExitInitializationMode (static equilibrium: the string hanging
from the block at rest), so the outputs are valid right after initialization; the numba
kernels are compiled there too (a few seconds the first time in a fresh folder). Each doStep
holds the inputs over the communication step (internal Newmark steps of ``internal_step``).
FMU state (fmi2Get/SetFMUstate, serializable) is the complete numerical state.
"""

from __future__ import annotations

import math
from typing import Any

import drillsim_fmu_common as common
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.variables import Boolean, Real, String

common.preload_native_libraries("scipy.linalg", "numba")  # see there: exit-time aborts

#: Case used when the master does not set ``case`` (overridden by the build's defaults file).
DEFAULT_CASE = "appalachia"

INPUTS = (
    ("hook_load", "N", "upward force the draw-works puts on the hook/block"),
    ("top_drive_torque", "N.m", "torque the top-drive motor puts on the string (clockwise +)"),
    ("pump_flow", "m3/s", "mud flow through the motor (>= 0)"),
)
OUTPUTS = (
    ("tool_face", "deg", "motor-bend orientation now, [0, 360)"),
    ("tool_face_mwd", "deg", "tool face as the MWD reports it: sampled and late"),
    ("wob", "N", "weight on bit"),
    ("tob", "N.m", "torque on bit"),
    ("surface_torque", "N.m", "torque in the top of the string (torque sub)"),
    ("hook_load_measured", "N", "axial force at the top of the string (hook-load sensor)"),
    ("top_drive_speed", "rad/s", "top-drive speed (clockwise +)"),
    ("top_drive_angle", "rad", "top-drive angle, unwrapped"),
    ("block_velocity", "m/s", "block velocity, positive downward"),
    ("block_position", "m", "block position, positive downward"),
    ("bit_speed", "rad/s", "bit speed over ground (string + motor)"),
    ("bit_depth", "m", "measured depth of the bit"),
    ("hole_depth", "m", "measured depth of the hole"),
    ("rop", "m/s", "rate the hole deepens"),
    ("motor_differential_pressure", "Pa", "mud-motor differential pressure"),
    ("motor_speed", "rad/s", "motor rotor speed relative to the housing"),
    ("static_hook_load", "N", "hook load holding the string at rest (block included); "
                              "a bias for the hoist controller"),
)
BOOLEAN_OUTPUTS = (("on_bottom", "bit in contact with the hole bottom"),)
PARAMETERS = (
    ("internal_step", "s", 1e-3, "Newmark step inside one communication step"),
    ("mwd_update_period", "s", 20.0, "MWD tool-face update period"),
    ("mwd_latency", "s", 5.0, "delay before an MWD update arrives at surface"),
    ("tool_face_offset", "deg", 0.0, "scribe offset"),
)


class DrillString(common.SlaveBasics, Fmi2Slave):
    author = "drillsim"
    description = ("First-principles drill-string model (axial + torsional FE, stick/slip "
                   "friction, bit-rock interaction, mud motor, MWD tool-face telemetry)")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.01)

    UNITS: dict[str, str] = {
        **{name: unit for name, unit, _ in INPUTS},
        **{name: unit for name, unit, _ in OUTPUTS},
        **{name: unit for name, unit, _, _ in PARAMETERS},
    }
    #: Values saved with the FMU state besides the simulation's own state.
    STATE_VALUES = (tuple(n for n, _, _ in INPUTS) + tuple(n for n, _, _ in OUTPUTS)
                    + tuple(n for n, _ in BOOLEAN_OUTPUTS))

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        defaults = common.load_defaults(self.resources, "DrillString")
        self._params = common.Parameters()
        self._sim: Any = None
        self._mwd: Any = None
        self._ready = False
        self._failure: str | None = None
        self._time = 0.0

        common.add_inputs(self, INPUTS)
        common.add_outputs(self, OUTPUTS)
        for name, desc in BOOLEAN_OUTPUTS:
            setattr(self, name, False)
            self.register_variable(Boolean(name, causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete,
                                           initial=Fmi2Initial.exact, description=desc))
        self.case = str(defaults.get("case", DEFAULT_CASE))
        self.register_variable(String(
            "case", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            description="case TOML path or the name of a bundled example case",
            setter=self._params.setter(self, "case")))
        for name, _, value, desc in PARAMETERS:
            setattr(self, name, float(defaults.get(name, value)))
            if name in defaults:  # a preset in the defaults file counts as set
                self._params.explicit.add(name)
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=desc + " (if not set: the case file's value)",
                setter=self._params.setter(self, name)))

    # ------------------------------------------------------------------ initialization
    def exit_initialization_mode(self) -> None:
        common.initialize(self, "DrillString", self._initialize)

    def _initialize(self) -> None:
        from drillsim.case import load_case
        from drillsim.errors import DrillsimError
        from drillsim.simulator import Simulation
        from drillsim.telemetry import MwdTelemetry

        self._sim = self._mwd = None
        explicit = self._params.explicit
        try:
            case = load_case(str(self.case))
        except DrillsimError as exc:
            raise common.FmuError(f"parameter case = {self.case!r}: {exc}") from None
        if "tool_face_offset" in explicit:
            offset = float(self.tool_face_offset)
            if not math.isfinite(offset):
                raise common.FmuError(f"parameter tool_face_offset must be finite, got {offset}")
            try:
                case = case.with_overrides({"mwd.tool_face_offset_deg": offset})
            except DrillsimError as exc:
                raise common.FmuError(f"parameter tool_face_offset = {offset!r}: {exc}") from None
        mwd_case = case.values["mwd"]
        dt = (float(self.internal_step) if "internal_step" in explicit
              else case.value("solver", "dt_s"))
        if not (math.isfinite(dt) and dt > 0.0):
            raise common.FmuError(f"parameter internal_step must be > 0 s and finite, got {dt!r}")
        period = (float(self.mwd_update_period) if "mwd_update_period" in explicit
                  else mwd_case["update_period_s"])
        latency = float(self.mwd_latency) if "mwd_latency" in explicit else mwd_case["latency_s"]

        try:
            sim = Simulation(case, dt=dt)
        except DrillsimError as exc:
            raise common.FmuError(f"case {case.source}: {exc}") from None
        try:
            mwd = MwdTelemetry(period, latency, initial_deg=sim.tool_face_deg())
        except DrillsimError as exc:
            raise common.FmuError(f"parameter {exc}") from None
        # Compile the kernels now (first use in this folder), then restore the rest state.
        rest = sim.get_state()
        sim.step(sim.static_hook_load_n, 0.0, 0.0, sim.dt)
        sim.set_state(rest)

        self.internal_step = sim.dt
        self.mwd_update_period = mwd.update_period_s
        self.mwd_latency = mwd.latency_s
        self.tool_face_offset = sim.model.tool_face_offset_deg
        self._sim, self._mwd = sim, mwd
        out = sim.outputs()
        self._commit(out, mwd.step(self._time, out["tool_face"]))

    def _commit(self, out: dict[str, Any], tool_face_mwd: float) -> None:
        for name, _, _ in OUTPUTS:
            if name in out:
                setattr(self, name, float(out[name]))
        self.tool_face_mwd = float(tool_face_mwd)
        self.static_hook_load = float(self._sim.static_hook_load_n)
        self.on_bottom = bool(out["on_bottom"])

    # ------------------------------------------------------------------ stepping
    def do_step(self, current_time: float, step_size: float) -> bool:
        return common.step(self, current_time, step_size, self._advance)

    def _advance(self, current_time: float, step_size: float) -> None:
        common.finite_inputs((name, getattr(self, name)) for name, _, _ in INPUTS)
        if self.pump_flow < 0.0:
            raise common.FmuError(f"input pump_flow must be >= 0 (no reverse circulation "
                                  f"through the motor), got {self.pump_flow!r}")
        from drillsim.errors import SimulationError

        try:
            out = self._sim.step(float(self.hook_load), float(self.top_drive_torque),
                                 float(self.pump_flow), step_size)
        except SimulationError as exc:  # the state is spoilt: only a rollback can go on
            self._failure = (f"{exc}; restore an earlier state (fmi2SetFMUstate) or "
                             "re-instantiate to go on")
            raise common.FmuError(self._failure) from None
        self._commit(out, self._mwd.step(current_time + step_size, out["tool_face"]))

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        inner = None
        if self._ready:
            inner = {"sim": self._sim.get_state(), "mwd": self._mwd.get_state()}
        return common.capture(self, self.STATE_VALUES, inner)

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        def restore_inner(inner: dict[str, Any]) -> None:
            self._sim.set_state(inner["sim"])
            self._mwd.set_state(inner["mwd"])

        common.restore(self, state, restore_inner)
