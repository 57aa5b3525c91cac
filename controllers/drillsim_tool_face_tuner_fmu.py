"""ToolFaceTuner.fmu: the tool-face controller's model (K, T_d, τ) while drilling ahead, the tuner
of ``drillsim.autotune.tuner.ToolFaceTuner``.

Inputs, SI: ``bit_depth``, ``hole_depth`` [m MD] (the DrillString plant's outputs),
``rop_setpoint`` [m/s] (the Schedule's ``block_velocity_setpoint``) read only while ``sliding``
(Boolean, default true: e.g. the Schedule's ``tool_face_active``), the friction estimate
``mu_open``, ``mu_cased`` and their 1σ ``mu_open_sd``, ``mu_cased_sd`` (FrictionEstimator.fmu's
outputs of the same names). Outputs: ``plant_gain`` [-], ``dead_time`` [s], ``time_constant``
[s] — connect them to ToolFaceController.fmu's ``plant_gain_in``, ``dead_time_in``,
``time_constant_in`` — 0 until the first doStep ("not connected" for the controller: it keeps
its parameters), then the published values; ``retunes`` (publications so far), ``outside_map``
(the last point was outside the map's grid), ``tests_done`` / ``tests_failed`` (background
slide tests).

Parameters: ``tau_map`` (a map CSV: a path, or a bundled map name, default ``appalachia_slide``:
the Appalachia well's map of the ``tau_map`` study), ``policy`` outside the grid (``clamp``,
``linear`` or ``error``), ``background`` slide tests (``off``, ``thread``, ``process`` or
``inline``; a process needs a master whose Python can start one, e.g. fmpy; ``inline`` runs
the test inside the doStep that starts it, deterministic, but that doStep takes the test's
5–20 s of wall time) on ``case``, and the Real
settings of ``drillsim.autotune.tuner.TunerSettings`` by the names below (SI).

Invalid grid points of the map are filled from the nearest valid one and listed in a warning at
initialization. Each doStep(t, h) gives the tuner the inputs present at t and holds the outputs
over the step.
A sample the tuner cannot use (a negative or non-finite depth) is not an error: it is logged as
a warning (once per distinct message) and the outputs are held.
"""

from __future__ import annotations

from typing import Any

import drillsim_fmu_common as common
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, String

_FT = 0.3048  # m per ft (SI default values below only)
_FT_PER_H = _FT / 3600.0

INPUTS = (
    ("bit_depth", "m", "measured depth of the bit"),
    ("hole_depth", "m", "measured depth of the hole (the map is read here)"),
    ("rop_setpoint", "m/s", "ROP set point (read while sliding is true)"),
    ("mu_open", "1", "open-hole friction factor estimate (newest zone)"),
    ("mu_cased", "1", "cased-hole friction factor estimate"),
    ("mu_open_sd", "1", "1-sigma of mu_open"),
    ("mu_cased_sd", "1", "1-sigma of mu_cased"),
)
SLIDING = ("sliding", "the ROP set point is a sliding one (false: it is not read)")
OUTPUTS = (
    ("plant_gain", "1", "K for the tool-face controller (0 before the first doStep)"),
    ("dead_time", "s", "T_d for the tool-face controller (0 before the first doStep)"),
    ("time_constant", "s", "tau for the tool-face controller (0 before the first doStep)"),
)
INTEGER_OUTPUTS = (
    ("retunes", "publications of new (K, T_d, tau) so far"),
    ("tests_done", "background slide tests finished"),
    ("tests_failed", "background slide tests that were invalid or failed"),
)
OUTSIDE = ("outside_map", "the last point was outside the map's grid")
# name, unit, default (SI), TunerSettings field, description
PARAMETERS = (
    ("hysteresis", "1", 0.10, "hysteresis", "relative change that publishes new values"),
    ("max_extrapolation", "1", 0.5, "max_extrapolation",
     "policy linear: at most this fraction of the edge cell beyond the grid"),
    ("max_mu_sd", "1", 0.05, "max_mu_sd", "friction estimates with a larger 1-sigma are not used"),
    ("prior_mu_open", "1", 0.3, "prior_mu_open", "mu_open until a usable estimate arrives"),
    ("default_rop", "m/s", 60.0 * _FT_PER_H, "default_rop_m_s",
     "sliding ROP until a sliding set point arrives"),
    ("min_rop", "m/s", 1.0 * _FT_PER_H, "min_rop_m_s", "a smaller ROP set point is not read"),
    ("test_depth", "m", 90.0 * _FT, "test_depth_m",
     "background tests: re-test after the hole moved this far"),
    ("test_mu_change", "1", 0.03, "test_mu_change",
     "background tests: re-test after mu_open moved this much"),
    ("test_observe", "s", 900.0, "test_observe_s",
     "background tests: tool face observed this long after the move"),
)
STRINGS = (
    ("tau_map", "appalachia_slide", "tau map CSV: a path or a bundled map name"),
    ("policy", "clamp", "outside the map's grid: clamp, linear or error"),
    ("background", "off", "background slide tests: off, thread, process or inline"),
    ("case", "appalachia", "case the background slide tests run on"),
)
STATE_VALUES = (tuple(n for n, _, _ in INPUTS) + tuple(n for n, _, _ in OUTPUTS)
                + tuple(n for n, _ in INTEGER_OUTPUTS) + (SLIDING[0], OUTSIDE[0]))


class ToolFaceTuner(common.SlaveBasics, Fmi2Slave):
    author = "drillsim"
    description = ("Tool-face tuner: depth, sliding ROP and friction estimate -> K, T_d, tau "
                   "for the tool-face controller, from the tau map (drillsim.autotune)")

    UNITS: dict[str, str] = {
        **{n: u for n, u, _ in INPUTS}, **{n: u for n, u, _ in OUTPUTS},
        **{p[0]: p[1] for p in PARAMETERS},
    }

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        defaults = self.begin_block("ToolFaceTuner", INPUTS, PARAMETERS)
        for name, value, desc in STRINGS:
            setattr(self, name, str(defaults.get(name, value)))
            self.register_variable(String(name, causality=Fmi2Causality.parameter,
                                          variability=Fmi2Variability.fixed, description=desc))
        self.sliding = True
        self.register_variable(Boolean(SLIDING[0], causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete,
                                       description=SLIDING[1]))
        common.add_outputs(self, OUTPUTS)
        for name, desc in INTEGER_OUTPUTS:
            setattr(self, name, 0)
            self.register_variable(Integer(name, causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete,
                                           initial=Fmi2Initial.exact, description=desc))
        self.outside_map = False
        self.register_variable(Boolean(OUTSIDE[0], causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact, description=OUTSIDE[1]))
        self._logged = ""

    def exit_initialization_mode(self) -> None:
        common.initialize(self, "ToolFaceTuner", self._initialize)

    def _initialize(self) -> None:
        from pathlib import Path

        from drillsim.autotune.tuner import ToolFaceTuner as Tuner
        from drillsim.autotune.tuner import TunerSettings, resolve_map
        from drillsim.errors import DrillsimError

        if self._ctrl is not None:
            self._ctrl.close()
        self._ctrl = None
        kwargs = {field: float(getattr(self, name)) for name, _, _, field, _ in PARAMETERS}
        try:
            settings = TunerSettings(policy=str(self.policy), background=str(self.background),
                                     **kwargs)
            case = None if settings.background == "off" else str(self.case)
            here = Path(self.resources) if self.resources else None
            tuner = Tuner(resolve_map(str(self.tau_map), relative_to=here), settings, case=case)
        except DrillsimError as exc:
            raise common.FmuError(f"parameters: {exc}") from None
        self._ctrl = tuner
        self._logged = ""
        if tuner.table is not None and tuner.table.filled:  # invalid grid points: say so
            self.log(("tau map: invalid grid points filled from the nearest valid: "
                      + "; ".join(tuner.table.filled)).replace("%", "%%"), Fmi2Status.warning)
        for name, _, _ in OUTPUTS:
            setattr(self, name, 0.0)
        for name, _ in INTEGER_OUTPUTS:
            setattr(self, name, 0)
        self.outside_map = False

    def do_step(self, current_time: float, step_size: float) -> bool:
        return common.step(self, current_time, step_size, self._advance)

    def _advance(self, current_time: float, step_size: float) -> None:
        from drillsim.errors import DrillsimError

        v = {n: float(getattr(self, n)) for n, _, _ in INPUTS}
        try:
            out = self._ctrl.update(current_time, v["bit_depth"], v["hole_depth"],
                                    v["rop_setpoint"] if self.sliding else 0.0, v["mu_open"],
                                    v["mu_cased"], v["mu_open_sd"], v["mu_cased_sd"])
        except DrillsimError as exc:  # a sample it cannot use: held, said once
            self._warn(current_time, f"sample not used ({exc}); outputs held")
            return
        if out.retunes > 0:
            self.plant_gain = out.plant_gain
            self.dead_time = out.dead_time_s
            self.time_constant = out.time_constant_s
        self.retunes = int(out.retunes)
        self.tests_done, self.tests_failed = int(out.tests_done), int(out.tests_failed)
        self.outside_map = bool(out.outside)
        if out.message:
            self._warn(current_time, out.message)

    def _warn(self, current_time: float, message: str) -> None:
        if message != self._logged:  # a new problem: say it once
            self._logged = message
            self.log(f"t = {current_time:g} s: {message}".replace("%", "%%"),
                     Fmi2Status.warning)

    def terminate(self) -> None:
        if self._ctrl is not None:
            self._ctrl.close()

    def _get_fmu_state(self) -> dict[str, Any]:
        inner = None
        if self._ready:
            inner = {"tuner": self._ctrl.get_state(), "logged": self._logged}
        return common.capture(self, STATE_VALUES, inner)

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        def restore_inner(inner: dict[str, Any]) -> None:
            self._ctrl.set_state(inner["tuner"])
            self._logged = str(inner["logged"])

        common.restore(self, state, restore_inner)
