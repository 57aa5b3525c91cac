"""Shared helpers of the drillsim FMUs (DrillString, HoistPI, TopDrivePI, ToolFaceController,
Schedule): units for modelDescription.xml, parameter bookkeeping, error reporting.

Every FMU bundles this module next to its slave module (``resources/``) together with the
``drillsim`` package, identically: pythonfmu FMUs loaded in one process share top-level module
names, so all FMUs of one build must carry the same copy.

Nothing here is physics or a control law; those live in ``drillsim``.

Why the pieces look the way they do (pythonfmu 0.7.0):

- The slave class must name ``Fmi2Slave`` as its last base in its own ``class`` line (the
  builder finds it with a regular expression), so the shared behaviour is functions and
  mixins listed before it: ``class Name(common.SlaveBasics, Fmi2Slave)``,
  ``class Name(common.PlantSlave, Fmi2Slave)``.
- A Python exception in any FMI call becomes fmi2Fatal. The slaves catch everything, log an
  fmi2Error message and return ``False`` from ``do_step`` (fmi2Discard). An error during
  initialization cannot change the status of fmi2ExitInitializationMode without being fatal,
  so it is logged there (status fmi2Error) and every later doStep is refused (fmi2Discard)
  with the same message.
- The wrapper forwards log messages only when the master turned logging on
  (``loggingOn``/``debug_logging=True``); errors are therefore also written to stderr
  (set ``DRILLSIM_FMU_QUIET=1`` to silence that). It passes the text as the logger's printf
  format, so '%' must be escaped.
"""

from __future__ import annotations

import json
import math
import os
import sys
import traceback
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement

from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Real


def pin_cxx_runtime() -> None:
    """Keep the C++ runtime loaded for the life of the process (Linux).

    A Python host is plain C: the FMU's binary is what brings libstdc++ into the process.
    When the master frees the FMU (fmpy unloads its binary), libraries that were loaded
    while it lived (llvmlite for numba, scipy's) can be left with exit-time destructors
    against a runtime that went away. Measured here with a fresh venv, DrillString alone,
    `fmi2FreeInstance` then exit: 3 aborts in 4 runs without this, 0 in 4 with it.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        ctypes.CDLL("libstdc++.so.6")  # never closed: the reference lives with the process
    except OSError:
        pass


def preload_native_libraries(*modules: str) -> None:
    """Import native-code packages now, while the FMU is being instantiated.

    With pythonfmu 0.7.0 a process that loads scipy (libgfortran) or numba (llvmlite) for the
    first time after a pythonfmu FMU started up often aborts at exit: glibc reports
    "corrupted double-linked list" in a library finalizer (libgfortran's close_units,
    openblas's thread shutdown) after all the work is done; seen with fmpy and libcosim as
    masters. Importing them at the FMU's import makes that rare; a master that imports scipy
    and numba before instantiating the first FMU makes it rarer still.
    """
    import importlib

    pin_cxx_runtime()
    for name in modules or ("scipy.linalg",):
        if name in sys.modules:
            continue
        try:
            importlib.import_module(name)
        except ImportError:  # optional here; drillsim reports what it really needs
            pass


preload_native_libraries()

#: File with the build's default parameter values (the gains tuned for the default case),
#: written by build_fmu.py into every FMU's resources folder.
DEFAULTS_FILE = "drillsim_fmu_defaults.json"

# --------------------------------------------------------------------------- units
# SI unit -> (base-unit exponents, factor to the SI base units, description)
_BASE_UNITS: dict[str, dict[str, float]] = {
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m3/s": {"m": 3, "s": -1},
    "deg": {"rad": 1},
    "s": {"s": 1},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N/m": {"kg": 1, "s": -2},
    "m/s/N": {"kg": -1, "s": 1},
    "N/Pa": {"m": 2},
    "deg/Pa": {"rad": 1, "kg": -1, "m": 1, "s": 2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "1": {},
}
#: Canonical order of <UnitDefinitions>.
UNIT_ORDER = tuple(_BASE_UNITS)


def _unit_factors() -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """BaseUnit factors and DisplayUnit factors (display = factor · SI), from drillsim.units."""
    from drillsim.units import DEG, FT, FT_PER_H, FTLBF, GPM, LBF, PSI, RPM

    base_factor = {"deg": DEG, "deg/Pa": DEG}
    display = {
        "N": {"lbf": 1.0 / LBF, "klbf": 1.0 / (1000.0 * LBF)},
        "N.m": {"ft.lbf": 1.0 / FTLBF},
        "m": {"ft": 1.0 / FT},
        "m/s": {"ft/h": 1.0 / FT_PER_H},
        "rad": {"deg": 1.0 / DEG},
        "rad/s": {"rpm": 1.0 / RPM},
        "rad/s2": {"rpm/s": 1.0 / RPM},
        "Pa": {"psi": 1.0 / PSI},
        "m3/s": {"gpm": 1.0 / GPM},
        "deg": {"deg": 1.0},
        "deg/Pa": {"deg/psi": PSI},
    }
    return base_factor, display


#: The display unit each SI unit gets by default (oilfield units).
DEFAULT_DISPLAY_UNIT = {
    "N": "lbf",
    "N.m": "ft.lbf",
    "m": "ft",
    "m/s": "ft/h",
    "rad": "deg",
    "rad/s": "rpm",
    "rad/s2": "rpm/s",
    "Pa": "psi",
    "m3/s": "gpm",
    "deg": "deg",
    "deg/Pa": "deg/psi",
}


def _unit_spec(spec: str | tuple[str, str | None]) -> tuple[str, str | None]:
    if isinstance(spec, tuple):
        return spec
    return spec, DEFAULT_DISPLAY_UNIT.get(spec)


def finish_model_description(root: Element, units: Mapping[str, str | tuple[str, str | None]],
                             feedthrough: Mapping[str, Iterable[str]] | None = None
                             ) -> Element:
    """Add ``unit``/``displayUnit`` to every Real, a <UnitDefinitions> block and the
    <ModelStructure> output dependencies (:func:`set_model_structure`).

    ``units`` maps each Real variable's name to its SI unit (display unit by default from
    ``DEFAULT_DISPLAY_UNIT``) or to ``(unit, display_unit)``. A Real without a unit is an
    error (the build must not silently produce a unit-less variable). ``feedthrough``: see
    :func:`set_model_structure` (default: no output depends on an input of the same time).
    """
    base_factor, display = _unit_factors()
    used: set[str] = set()
    variables = root.find("ModelVariables")
    if variables is None:
        raise ValueError("modelDescription has no ModelVariables")
    for sv in variables.findall("ScalarVariable"):
        real = sv.find("Real")
        if real is None:
            continue
        name = sv.get("name", "")
        if name not in units:
            raise ValueError(f"Real variable {name!r} has no unit")
        unit, disp = _unit_spec(units[name])
        if unit not in _BASE_UNITS:
            raise ValueError(f"variable {name!r}: unit {unit!r} is not defined")
        if disp is not None and disp not in display.get(unit, {}):
            raise ValueError(f"variable {name!r}: display unit {disp!r} is not one of {unit!r}")
        real.set("unit", unit)
        if disp is not None:
            real.set("displayUnit", disp)
        used.add(unit)
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    defs = Element("UnitDefinitions")
    for unit in UNIT_ORDER:
        if unit not in used:
            continue
        u = SubElement(defs, "Unit", {"name": unit})
        attrs = {k: str(v) for k, v in _BASE_UNITS[unit].items()}
        if unit in base_factor:
            attrs["factor"] = repr(base_factor[unit])
        if attrs:
            SubElement(u, "BaseUnit", attrs)
        for dname, factor in display.get(unit, {}).items():
            SubElement(u, "DisplayUnit", {"name": dname, "factor": repr(factor)})
    # FMI 2.0 schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
    children = list(root)
    index = 0
    for i, child in enumerate(children):
        if child.tag in ("ModelExchange", "CoSimulation"):
            index = i + 1
    root.insert(index, defs)
    set_model_structure(root, feedthrough or {})
    return root


def set_model_structure(root: Element, feedthrough: Mapping[str, Iterable[str]]) -> Element:
    """Write <ModelStructure>: every output as an <Unknown> of <Outputs> with its
    ``dependencies`` (1-based indices of ModelVariables), outputs whose ``initial`` is not
    "exact" also under <InitialUnknowns> (FMI 2.0 §2.2.8).

    ``feedthrough`` maps an output to the variables (inputs) its value at a communication
    point depends on *at that same point* (direct feedthrough). Every drillsim block and
    plant computes its outputs in doStep from the inputs of the previous communication
    point and holds them (a sampled-data block: setting an input never changes an output
    before the next doStep), so the default, ``dependencies=""`` for every output, is the
    truth; a master then finds no algebraic loop in a plant-controller loop. Without the
    attribute FMI reads "depends on every input".
    """
    variables = root.find("ModelVariables")
    if variables is None:
        raise ValueError("modelDescription has no ModelVariables")
    index: dict[str, int] = {}
    outputs: list[tuple[str, Element]] = []
    for i, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        index[sv.get("name", "")] = i
        if sv.get("causality") == "output":
            outputs.append((sv.get("name", ""), sv))
    unknown = set(feedthrough) - {name for name, _ in outputs}
    if unknown:
        raise ValueError(f"feedthrough for variables that are not outputs: {sorted(unknown)}")

    def deps(name: str) -> str:
        try:
            return " ".join(str(index[v]) for v in feedthrough.get(name, ()))
        except KeyError as exc:
            raise ValueError(f"output {name!r} depends on an unknown variable {exc}") from None

    for old in root.findall("ModelStructure"):
        root.remove(old)
    structure = SubElement(root, "ModelStructure")
    if outputs:
        outs = SubElement(structure, "Outputs")
        for name, _ in outputs:
            SubElement(outs, "Unknown", {"index": str(index[name]), "dependencies": deps(name)})
    initial = [(n, sv) for n, sv in outputs if sv.get("initial", "calculated") != "exact"]
    if initial:
        inits = SubElement(structure, "InitialUnknowns")
        for name, _ in initial:
            SubElement(inits, "Unknown", {"index": str(index[name]), "dependencies": deps(name)})
    return root


# --------------------------------------------------------------------------- variables


def add_inputs(slave: Any, specs: Iterable[tuple[str, ...]]) -> None:
    """Register continuous Real inputs ``(name, unit, description)``, starting at 0."""
    for name, _unit, desc in specs:
        setattr(slave, name, 0.0)
        slave.register_variable(Real(name, causality=Fmi2Causality.input,
                                     variability=Fmi2Variability.continuous, description=desc))


def add_outputs(slave: Any, specs: Iterable[tuple[str, ...]]) -> None:
    """Register continuous Real outputs ``(name, unit, description)`` (``initial="exact"``);
    an attribute the slave already set keeps its value, others start at 0."""
    for name, _unit, desc in specs:
        if not hasattr(slave, name):
            setattr(slave, name, 0.0)
        slave.register_variable(Real(name, causality=Fmi2Causality.output,
                                     variability=Fmi2Variability.continuous,
                                     initial=Fmi2Initial.exact, description=desc))


def add_parameters(slave: Any, specs: Iterable[tuple[Any, ...]],
                   defaults: Mapping[str, Any]) -> None:
    """Register fixed Real parameters ``(name, unit, default, ..., description)``; the build's
    defaults file overrides the default."""
    for spec in specs:
        name, value, desc = spec[0], spec[2], spec[-1]
        setattr(slave, name, float(defaults.get(name, value)))
        slave.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                     variability=Fmi2Variability.fixed, description=desc))


class SlaveBasics:
    """What every drillsim slave does the same way (mix in before ``Fmi2Slave``): units in
    the model description from ``UNITS``, the start time kept in ``_time``."""

    UNITS: dict[str, str] = {}
    #: output -> inputs it depends on at the same communication point (none: all are
    #: computed in doStep and held, see :func:`set_model_structure`)
    FEEDTHROUGH: dict[str, tuple[str, ...]] = {}

    def to_xml(self, model_options: dict[str, str] | None = None):
        return finish_model_description(super().to_xml(model_options or {}),  # type: ignore[misc]
                                        self.UNITS, self.FEEDTHROUGH)

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._time = float(start_time)

    def begin_block(self, model: str, inputs: Iterable[tuple[str, str, str]] = (),
                    parameters: Iterable[tuple[Any, ...]] = ()) -> dict[str, Any]:
        """Start a controller block's ``__init__``: the build's defaults for ``model``, the
        fields every block keeps (law ``_ctrl``, ``_ready``, ``_failure``, ``_time``) and
        its inputs and Real parameters registered; returns the defaults."""
        defaults = load_defaults(self.resources, model)  # type: ignore[attr-defined]
        self._ctrl: Any = None
        self._ready = False
        self._failure: str | None = None
        self._time = 0.0
        add_inputs(self, inputs)
        add_parameters(self, parameters, defaults)
        return defaults


# --------------------------------------------------------------------------- the package


def ensure_drillsim(resources: str | os.PathLike[str] | None) -> None:
    """Keep the shared ``drillsim`` package usable when the folder it was imported from is
    gone (call before importing from it).

    All FMUs in a process share one imported ``drillsim``: the copy of the first FMU that
    imported it. Masters such as fmpy's ``simulate_fmu`` delete an FMU's extracted folder
    when its run ends, and the next FMU then finds neither drillsim's modules not yet
    imported nor its bundled examples. This points both at this FMU's own, identical copy.
    Nothing changes while the original folder exists (e.g. an installed drillsim).
    """
    mod = sys.modules.get("drillsim")
    if mod is None or not resources:
        return  # the import will find this FMU's copy (resources is first on sys.path)
    own = Path(resources) / "drillsim"
    if not own.is_dir():
        return
    paths = list(getattr(mod, "__path__", []))
    if not any(Path(p).is_dir() for p in paths) and str(own) not in paths:
        mod.__path__.append(str(own))
    res = sys.modules.get("drillsim.resources")
    if res is not None and not Path(res.EXAMPLES_DIR).is_dir():
        res.EXAMPLES_DIR = own / "examples"


# --------------------------------------------------------------------------- defaults


def load_defaults(resources: str | os.PathLike[str] | None, model: str) -> dict[str, Any]:
    """The build's default parameters for ``model`` (empty when the file is absent)."""
    if not resources:
        return {}
    path = Path(resources) / DEFAULTS_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    section = data.get(model, {})
    return section if isinstance(section, dict) else {}


class Parameters:
    """Remembers which parameters the master set (``explicit``): a parameter left alone may
    take its value from the case file instead."""

    def __init__(self) -> None:
        self.explicit: set[str] = set()

    def setter(self, owner: object, name: str) -> Callable[[Any], None]:
        def set_value(value: Any) -> None:
            setattr(owner, name, value)
            self.explicit.add(name)

        return set_value


# --------------------------------------------------------------------------- errors


class FmuError(Exception):
    """An error with a message meant for the user as is (names the variable/parameter)."""


def finite_inputs(values: Iterable[tuple[str, float]], allow_nan: Iterable[str] = ()) -> None:
    """Raise FmuError naming the first input that is not finite (NaN allowed for some)."""
    nan_ok = set(allow_nan)
    for name, value in values:
        v = float(value)
        if math.isnan(v) and name in nan_ok:
            continue
        if not math.isfinite(v):
            raise FmuError(f"input {name} must be finite, got {v!r}")


def describe(exc: BaseException, what: str) -> str:
    """One message for an exception: ours and drillsim's as they are, others with a traceback."""
    from_drillsim = type(exc).__module__.startswith("drillsim.")
    if isinstance(exc, FmuError) or from_drillsim or isinstance(exc, ValueError):
        return f"{what}: {exc}"
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return f"{what}: unexpected {type(exc).__name__}: {exc}\n{tb}"


def report_error(slave: Any, message: str) -> str:
    """Log ``message`` with status fmi2Error (and to stderr unless DRILLSIM_FMU_QUIET=1).

    The FMI logger takes a printf format string and pythonfmu passes the text as that format,
    so '%' is escaped: an unescaped "%s" crashes a master whose logger formats the message
    (fmpy's does).
    """
    slave.log(message.replace("%", "%%"), Fmi2Status.error)
    if os.environ.get("DRILLSIM_FMU_QUIET", "") in ("", "0"):
        print(f"[{slave.modelName} {slave.instance_name}] ERROR: {message}", file=sys.stderr,
              flush=True)
    return message


def check_time(current_time: float, fmu_time: float, step_size: float) -> None:
    """The master's communication point must be the FMU's time (else it skipped a rollback)."""
    if not (math.isfinite(step_size) and step_size > 0.0):
        raise FmuError(f"communication step size must be > 0 and finite, got {step_size!r}")
    tol = max(1e-9 * max(1.0, abs(fmu_time)), 1e-6 * step_size)
    if not abs(current_time - fmu_time) <= tol:
        raise FmuError(f"doStep at t = {current_time!r} s, but the FMU is at t = {fmu_time!r} s "
                       "(restore an earlier state with fmi2SetFMUstate to go back)")


# --------------------------------------------------------------------------- slave plumbing
# The slaves keep three private attributes: ``_ready`` (initialized successfully),
# ``_failure`` (the message of the error that stopped it, or None) and ``_time`` (the FMU's
# time: the start time, then the end of the last successful step).


def initialize(slave: Any, what: str, init: Callable[[], None]) -> None:
    """Run ``init`` for fmi2ExitInitializationMode; an error is logged and remembered."""
    try:
        ensure_drillsim(slave.resources)
        init()
    except Exception as exc:  # every error becomes a logged message, never fmi2Fatal
        slave._ready = False
        slave._failure = report_error(slave, describe(exc, f"{what} initialization failed"))
    else:
        slave._ready = True
        slave._failure = None


def step(slave: Any, current_time: float, step_size: float,
         advance: Callable[[float, float], None]) -> bool:
    """fmi2DoStep: ``advance(current_time, step_size)`` computes and commits the new outputs
    (it must change nothing when it raises). Returns False (fmi2Discard) on any error."""
    if slave._failure is not None or not slave._ready:
        reason = slave._failure or "the FMU was not initialized"
        report_error(slave, f"doStep at t = {current_time:g} s refused: {reason}")
        return False
    try:
        check_time(current_time, slave._time, step_size)
        advance(current_time, step_size)
    except Exception as exc:
        report_error(slave, describe(exc, f"doStep at t = {current_time:g} s"))
        return False
    slave._time = current_time + step_size
    return True


def capture(slave: Any, names: Iterable[str], inner: Any) -> dict[str, Any]:
    """FMU state: time, status, the values of ``names`` (inputs and outputs) and ``inner``
    (the JSON-serialisable state of the wrapped drillsim objects, None before init)."""
    return {"time": slave._time, "ready": slave._ready, "failure": slave._failure,
            "values": {n: getattr(slave, n) for n in names}, "inner": inner}


def restore(slave: Any, state: Mapping[str, Any], restore_inner: Callable[[Any], None]) -> None:
    """Undo :func:`capture`; a state that does not fit is logged and stops the FMU."""
    try:
        if bool(state["ready"]) != bool(slave._ready):
            raise FmuError("the state comes from an instance in another phase "
                           "(initialized or not)")
        if slave._ready:
            restore_inner(state["inner"])
        for name, value in state["values"].items():
            setattr(slave, name, value)
        slave._time = float(state["time"])
        slave._failure = state["failure"]
    except Exception as exc:  # a bad state must not be fatal: refuse further steps
        slave._failure = report_error(slave, describe(exc, "fmi2SetFMUstate failed"))


# --------------------------------------------------------------------------- plant slaves
# DrillString and LumpedDrillString: the same ports and case/MWD parameters (docs/fmu_hosts.md),
# a different simulation behind them. Each wrapper keeps what is its own: the simulation it
# builds, its own parameters and the output descriptions.

#: The plant inputs ``(name, SI unit, description)``.
PLANT_INPUTS = (
    ("hook_load", "N", "upward force the draw-works puts on the hook/block"),
    ("top_drive_torque", "N.m", "torque the top-drive motor puts on the string (clockwise +)"),
    ("pump_flow", "m3/s", "mud flow through the motor (>= 0)"),
)
#: The plant's Real outputs ``(name, SI unit, description)`` (DrillString's descriptions).
PLANT_OUTPUTS = (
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
#: The plant's Boolean outputs ``(name, description)``.
PLANT_BOOLEAN_OUTPUTS = (("on_bottom", "bit in contact with the hole bottom"),)
#: The MWD parameters after ``internal_step`` ``(name, SI unit, default, description)``.
PLANT_MWD_PARAMETERS = (
    ("mwd_update_period", "s", 20.0, "MWD tool-face update period"),
    ("mwd_latency", "s", 5.0, "delay before an MWD update arrives at surface"),
    ("tool_face_offset", "deg", 0.0, "scribe offset"),
)


def plant_outputs(descriptions: Mapping[str, str]) -> tuple[tuple[str, str, str], ...]:
    """PLANT_OUTPUTS with the ``descriptions`` of some outputs (by name) replaced."""
    unknown = set(descriptions) - {name for name, _, _ in PLANT_OUTPUTS}
    if unknown:
        raise ValueError(f"not plant outputs: {sorted(unknown)}")
    return tuple((name, unit, descriptions.get(name, desc)) for name, unit, desc in PLANT_OUTPUTS)


def plant_units(*tables: Iterable[tuple[Any, ...]]) -> dict[str, str]:
    """``UNITS`` from variable tables whose rows are ``(name, SI unit, ...)``."""
    return {row[0]: row[1] for table in tables for row in table}


class PlantSlave(SlaveBasics):
    """What the plant slaves share (mix in before ``Fmi2Slave``): ports, the ``case`` and
    PARAMETERS parameters (one left alone takes the case file's value), MWD telemetry,
    stepping and FMU state.

    A subclass sets MODEL, DEFAULT_CASE, INPUTS, OUTPUTS, BOOLEAN_OUTPUTS, PARAMETERS
    (``internal_step``, then PLANT_MWD_PARAMETERS) and ``SPOILT_BY_FAILURE``, calls
    :meth:`_register_plant` in ``__init__`` and writes ``_initialize`` with
    :meth:`_plant_case`, :meth:`_plant_telemetry` and :meth:`_plant_start`. The simulation
    has ``step(hook_load, top_drive_torque, pump_flow, duration) -> outputs``, ``outputs()``,
    ``get_state``/``set_state``, ``tool_face_deg()``, ``dt``, ``model`` and
    ``static_hook_load_n``.
    """

    MODEL = ""
    DEFAULT_CASE = "appalachia"
    INPUTS: tuple[tuple[str, str, str], ...] = PLANT_INPUTS
    OUTPUTS: tuple[tuple[str, str, str], ...] = ()
    BOOLEAN_OUTPUTS: tuple[tuple[str, str], ...] = PLANT_BOOLEAN_OUTPUTS
    PARAMETERS: tuple[tuple[str, str, float, str], ...] = ()
    #: True: a SimulationError leaves the simulation's state spoilt (only a rollback goes
    #: on); False: the simulation restored its state and the inputs are the problem.
    SPOILT_BY_FAILURE = True

    def _register_plant(self, defaults: Mapping[str, Any],
                        strings: Iterable[tuple[str, str]] = ()) -> None:
        """Set up the bookkeeping and register inputs, outputs, the ``case`` String parameter,
        the ``strings`` String parameters ``(name, description)`` (their attributes set
        already) and PARAMETERS; the build's ``defaults`` preset values and count as set."""
        from pythonfmu.variables import Boolean, String

        self._params = Parameters()
        self._sim: Any = None
        self._mwd: Any = None
        self._ready = False
        self._failure: str | None = None
        self._time = 0.0

        add_inputs(self, self.INPUTS)
        add_outputs(self, self.OUTPUTS)
        for name, desc in self.BOOLEAN_OUTPUTS:
            setattr(self, name, False)
            self.register_variable(Boolean(name, causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete,
                                           initial=Fmi2Initial.exact, description=desc))
        self.case = str(defaults.get("case", self.DEFAULT_CASE))
        for name, desc in (("case", "case TOML path or the name of a bundled example case"),
                           *strings):
            self.register_variable(String(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=desc, setter=self._params.setter(self, name)))
        for name, _, value, desc in self.PARAMETERS:
            setattr(self, name, float(defaults.get(name, value)))
            if name in defaults:  # a preset in the defaults file counts as set
                self._params.explicit.add(name)
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=desc + " (if not set: the case file's value)",
                setter=self._params.setter(self, name)))

    # ------------------------------------------------------------------ initialization
    def exit_initialization_mode(self) -> None:
        initialize(self, self.MODEL, self._initialize)

    def _initialize(self) -> None:
        raise NotImplementedError

    def _plant_case(self) -> tuple[Any, float, float, float]:
        """Forget any earlier simulation; load ``case`` (with ``tool_face_offset`` if set)
        and resolve ``(case, internal_step [s], mwd_update_period [s], mwd_latency [s])``:
        a parameter left alone takes the case file's value."""
        from drillsim.case import load_case
        from drillsim.errors import DrillsimError

        self._sim = self._mwd = None
        explicit = self._params.explicit
        try:
            case = load_case(str(self.case))
        except DrillsimError as exc:
            raise FmuError(f"parameter case = {self.case!r}: {exc}") from None
        if "tool_face_offset" in explicit:
            offset = float(self.tool_face_offset)
            if not math.isfinite(offset):
                raise FmuError(f"parameter tool_face_offset must be finite, got {offset}")
            try:
                case = case.with_overrides({"mwd.tool_face_offset_deg": offset})
            except DrillsimError as exc:
                raise FmuError(f"parameter tool_face_offset = {offset!r}: {exc}") from None
        mwd_case = case.values["mwd"]
        dt = (float(self.internal_step) if "internal_step" in explicit
              else case.value("solver", "dt_s"))
        if not (math.isfinite(dt) and dt > 0.0):
            raise FmuError(f"parameter internal_step must be > 0 s and finite, got {dt!r}")
        period = (float(self.mwd_update_period) if "mwd_update_period" in explicit
                  else mwd_case["update_period_s"])
        latency = float(self.mwd_latency) if "mwd_latency" in explicit else mwd_case["latency_s"]
        return case, dt, period, latency

    def _plant_telemetry(self, sim: Any, period: float, latency: float) -> Any:
        """The MWD telemetry (update period and latency [s]) starting at ``sim``'s tool face."""
        from drillsim.errors import DrillsimError
        from drillsim.physics.telemetry import MwdTelemetry

        try:
            return MwdTelemetry(period, latency, initial_deg=sim.tool_face_deg())
        except DrillsimError as exc:
            raise FmuError(f"parameter {exc}") from None

    def _plant_start(self, sim: Any, mwd: Any) -> None:
        """Read the resolved parameters back, keep ``sim`` and ``mwd``, set the outputs."""
        self.internal_step = sim.dt
        self.mwd_update_period = mwd.update_period_s
        self.mwd_latency = mwd.latency_s
        self.tool_face_offset = sim.model.tool_face_offset_deg
        self._sim, self._mwd = sim, mwd
        out = sim.outputs()
        self._commit(out, mwd.step(self._time, out["tool_face"]))

    def _commit(self, out: dict[str, Any], tool_face_mwd: float) -> None:
        for name, _, _ in self.OUTPUTS:
            if name in out:
                setattr(self, name, float(out[name]))
        self.tool_face_mwd = float(tool_face_mwd)
        self.static_hook_load = float(self._sim.static_hook_load_n)
        self.on_bottom = bool(out["on_bottom"])

    # ------------------------------------------------------------------ stepping
    def do_step(self, current_time: float, step_size: float) -> bool:
        return step(self, current_time, step_size, self._advance)

    def _advance(self, current_time: float, step_size: float) -> None:
        finite_inputs((name, getattr(self, name)) for name, _, _ in self.INPUTS)
        if self.pump_flow < 0.0:
            raise FmuError(f"input pump_flow must be >= 0 (no reverse circulation "
                           f"through the motor), got {self.pump_flow!r}")
        from drillsim.errors import SimulationError

        try:
            out = self._sim.step(float(self.hook_load), float(self.top_drive_torque),
                                 float(self.pump_flow), step_size)
        except SimulationError as exc:
            if not self.SPOILT_BY_FAILURE:  # the state was restored; the inputs are the problem
                raise FmuError(str(exc)) from None
            self._failure = (f"{exc}; restore an earlier state (fmi2SetFMUstate) or "
                             "re-instantiate to go on")
            raise FmuError(self._failure) from None
        self._commit(out, self._mwd.step(current_time + step_size, out["tool_face"]))

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        inner = None
        if self._ready:
            inner = {"sim": self._sim.get_state(), "mwd": self._mwd.get_state()}
        names = (tuple(n for n, _, _ in self.INPUTS) + tuple(n for n, _, _ in self.OUTPUTS)
                 + tuple(n for n, _ in self.BOOLEAN_OUTPUTS))
        return capture(self, names, inner)

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        def restore_inner(inner: dict[str, Any]) -> None:
            self._sim.set_state(inner["sim"])
            self._mwd.set_state(inner["mwd"])

        restore(self, state, restore_inner)
