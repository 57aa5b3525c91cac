"""LumpedDrillString.fmu: the SCADA baseline plant (4-DOF lumped drill string, TOB(bit speed),
ROP look-up table) as an FMI 2.0 co-simulation slave, behind DrillString.fmu's ports.

The physics is ``drillsim.lumped.LumpedSimulation`` (see there and docs/lumped.md); the
tool-face telemetry ``drillsim.telemetry``. Inputs and outputs have DrillString's names and
units (INTERFACE.md §1), so an SSP system runs with either plant
(``drillsim cosim SYSTEM.ssp --replace DrillString=LumpedDrillString.fmu``).

Parameters: ``case``, ``internal_step``, ``mwd_update_period``, ``mwd_latency``,
``tool_face_offset`` as DrillString; ``rop_table`` (a table CSV path or bundled name) and the
lumped parameters (inertias, dampings, stiffnesses, masses, TOB scale). A parameter the master
sets wins; one left alone is derived from the case (``drillsim.lumped.
lumped_parameters_from_case``) and reads back as that value after initialization. The start
values in modelDescription.xml are those derived for the build's default case.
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

DEFAULT_CASE = "appalachia"
MODEL = "LumpedDrillString"

# DrillString.fmu's ports (drillstring_fmu.py); tests check that both FMUs declare the same.
INPUTS = (
    ("hook_load", "N", "upward force the draw-works puts on the hook/block"),
    ("top_drive_torque", "N.m", "torque the top-drive motor puts on the string (clockwise +)"),
    ("pump_flow", "m3/s", "mud flow through the motor (>= 0)"),
)
OUTPUTS = (
    ("tool_face", "deg", "motor-bend orientation (BHA angle) now, [0, 360)"),
    ("tool_face_mwd", "deg", "tool face as the MWD reports it: sampled and late"),
    ("wob", "N", "weight on bit"),
    ("tob", "N.m", "torque on bit (velocity-dependent law, MODEL §5)"),
    ("surface_torque", "N.m", "torque between top drive and string (torque sub)"),
    ("hook_load_measured", "N", "axial force between block and string (hook-load sensor)"),
    ("top_drive_speed", "rad/s", "top-drive speed (clockwise +)"),
    ("top_drive_angle", "rad", "top-drive angle, unwrapped"),
    ("block_velocity", "m/s", "block velocity, positive downward"),
    ("block_position", "m", "block position, positive downward"),
    ("bit_speed", "rad/s", "bit speed over ground (BHA + motor)"),
    ("bit_depth", "m", "measured depth of the bit"),
    ("hole_depth", "m", "measured depth of the hole"),
    ("rop", "m/s", "rate the hole deepens (ROP table)"),
    ("motor_differential_pressure", "Pa", "mud-motor differential pressure"),
    ("motor_speed", "rad/s", "motor rotor speed relative to the housing"),
    ("static_hook_load", "N", "hook load holding the string at rest (block included); "
                              "a bias for the hoist controller"),
)
BOOLEAN_OUTPUTS = (("on_bottom", "bit in contact with the hole bottom"),)
PARAMETERS = (
    ("internal_step", "s", 1e-3, "integration step inside one communication step"),
    ("mwd_update_period", "s", 20.0, "MWD tool-face update period"),
    ("mwd_latency", "s", 5.0, "delay before an MWD update arrives at surface"),
    ("tool_face_offset", "deg", 0.0, "scribe offset"),
)
#: LumpedParameters fields exposed as FMU parameters (name, unit, description).
LUMPED = (
    ("top_inertia", "kg.m2", "J_r: top drive + upper share of the string"),
    ("top_damping", "N.m.s/rad", "c_r: top-drive viscous loss"),
    ("bha_inertia", "kg.m2", "J_b: BHA + lower share of the string"),
    ("bha_damping", "N.m.s/rad", "c_b: string friction as viscous damping (SDT)"),
    ("torsional_stiffness", "N.m/rad", "k: string torsional stiffness (series G·J/L)"),
    ("top_mass", "kg", "m_r: block + upper share of the string"),
    ("top_axial_damping", "N.s/m", "c_ar: block viscous loss"),
    ("bha_mass", "kg", "m_b: BHA + lower share of the string"),
    ("bha_axial_damping", "N.s/m", "c_ab: BHA axial viscous damping"),
    ("axial_stiffness", "N/m", "k_a: string axial stiffness (series E·A/L)"),
    ("tob_scale", "N.m", "T_c of the velocity-dependent TOB law (MODEL §5: 350 ft·lbf)"),
)


class LumpedDrillString(common.SlaveBasics, Fmi2Slave):
    author = "drillsim"
    description = ("SCADA baseline drill-string model: 4-DOF lumped (top drive/block and BHA "
                   "joined by one spring per direction), TOB(bit speed), ROP look-up table")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.01)

    UNITS: dict[str, str] = {
        **{name: unit for name, unit, _ in INPUTS},
        **{name: unit for name, unit, _ in OUTPUTS},
        **{name: unit for name, unit, _, _ in PARAMETERS},
        **{name: unit for name, unit, _ in LUMPED},
    }
    STATE_VALUES = (tuple(n for n, _, _ in INPUTS) + tuple(n for n, _, _ in OUTPUTS)
                    + tuple(n for n, _ in BOOLEAN_OUTPUTS))

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        defaults = common.load_defaults(self.resources, MODEL)
        starts = defaults.get("start_values", {})  # informative: derived for the default case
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
        self.rop_table = str(starts.get("rop_table", "default_rop"))
        for name, desc in (("case", "case TOML path or the name of a bundled example case"),
                           ("rop_table", "ROP table CSV (wob_klbf,bit_rpm,rop_ft_per_h) path or "
                                         "bundled name (if not set: default_rop)")):
            self.register_variable(String(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=desc, setter=self._params.setter(self, name)))
        for name, _, value, desc in PARAMETERS:
            setattr(self, name, float(defaults.get(name, value)))
            if name in defaults:
                self._params.explicit.add(name)
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=desc + " (if not set: the case file's value)",
                setter=self._params.setter(self, name)))
        for name, _, desc in LUMPED:
            setattr(self, name, float(starts.get(name, 1.0)))
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=desc + " (if not set: derived from the case)",
                setter=self._params.setter(self, name)))

    # ------------------------------------------------------------------ initialization
    def exit_initialization_mode(self) -> None:
        common.initialize(self, MODEL, self._initialize)

    def _initialize(self) -> None:
        from drillsim.case import load_case
        from drillsim.errors import DrillsimError
        from drillsim.lumped import LumpedSimulation, lumped_parameters_from_case
        from drillsim.model import build_model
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
        overrides: dict[str, Any] = {name: float(getattr(self, name))
                                     for name, _, _ in LUMPED if name in explicit}
        if "rop_table" in explicit:
            overrides["rop_table"] = str(self.rop_table)
        try:
            model = build_model(case)
            params = lumped_parameters_from_case(model, overrides)
            sim = LumpedSimulation(model, params, dt=dt)
        except DrillsimError as exc:
            raise common.FmuError(f"case {case.source}: parameter {exc}") from None
        try:
            mwd = MwdTelemetry(period, latency, initial_deg=sim.tool_face_deg())
        except DrillsimError as exc:
            raise common.FmuError(f"parameter {exc}") from None
        self.internal_step = sim.dt
        self.mwd_update_period = mwd.update_period_s
        self.mwd_latency = mwd.latency_s
        self.tool_face_offset = model.tool_face_offset_deg
        for name, _, _ in LUMPED:
            setattr(self, name, float(getattr(params, name)))
        self.rop_table = params.rop_table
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
        except SimulationError as exc:  # the state was restored; the inputs are the problem
            raise common.FmuError(str(exc)) from None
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
