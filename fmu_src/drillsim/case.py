"""Case files (TOML, oilfield units in the key names): schema, defaults, validation, loading.

Every key has a default (thesis values where the thesis gives one) listed in ``SCHEMA``; an
unknown key, a wrong type or a value out of its physical range raises DrillsimError naming
the file and the ``section.key``. ``Case`` holds the checked values; ``Case.value(sec, key)``
reads them and ``Case.with_overrides`` makes a modified copy (used by sweeps and tests).
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drillsim.errors import DrillsimError
from drillsim.resources import resolve


@dataclass(frozen=True)
class Key:
    """One case-file key: default, type, allowed range (inclusive unless open) and meaning."""

    default: Any
    kind: type | tuple[type, ...]
    lo: float | None = None
    hi: float | None = None
    doc: str = ""
    lo_open: bool = False


NUM = (int, float)
INF = math.inf

SCHEMA: dict[str, dict[str, Key]] = {
    "well": {
        "survey": Key("vertical", str, doc="survey CSV (path relative to the case, or bundled)"),
        "casing_shoe_md_ft": Key(0.0, NUM, 0, 1e6, "casing shoe MD; above it `friction.cased`"),
        "hole_depth_ft": Key(None, NUM, 0, 1e6, "hole depth at start (default: the bit depth)"),
        "casing_sections": Key([], list, doc="[{top_md_ft, shoe_md_ft, friction, id_in, "
                               "name}, ...] casing sections, each with its own friction "
                               "factor (default friction.cased); friction.intervals win"),
        "extrapolate_survey": Key(False, bool, doc="allow a bit deeper than the last survey "
                                  "station (the path goes on straight along its tangent)"),
    },
    "string": {
        "components": Key(None, (str, list), doc="string CSV, or a list of component tables"),
        "bit_depth_ft": Key(None, NUM, 1, 1e6, "bit depth; drill pipe is fitted to reach it"),
        "element_length_ft": Key(30.0, NUM, 0.5, 1000, "target element length (one joint)"),
        "youngs_modulus_psi": Key(30e6, NUM, 1e5, 1e9, "E of steel"),
        "shear_modulus_psi": Key(11.5e6, NUM, 1e5, 1e9, "G of steel"),
        "steel_density_lb_per_ft3": Key(490.0, NUM, 100, 2000, "steel density"),
        "include_internal_mud_mass": Key(False, bool, doc="add the mud inside the pipe to inertia"),
    },
    "fluid": {
        "mud_weight_ppg": Key(10.0, NUM, 0, 25, "mud density (buoyancy)"),
    },
    "friction": {
        "cased": Key(0.1, NUM, 0, 2, "friction factor above the casing shoe (thesis: 0.1)"),
        "open_hole": Key(0.3, NUM, 0, 2, "friction factor below the shoe (thesis: 0.3)"),
        "static_to_kinetic_ratio": Key(1.0, NUM, 1, 5, "Stribeck μ_s/μ_k (1 = plain Coulomb)"),
        "stribeck_velocity_ft_per_s": Key(0.1, NUM, 0, 100, "Stribeck speed v_s", lo_open=True),
        "intervals": Key([], list, doc="[[top_md_ft, bottom_md_ft, mu], ...] overrides by MD"),
    },
    "bit": {
        "aggressiveness": Key(1.2, NUM, 0, 5, "μ_b, TOB = μ_b·WOB·D/3 (aggressive PDC in shale)"),
        "diameter_in": Key(None, NUM, 1, 40, "bit diameter (default: the bit component's OD)"),
        "cutting_threshold_rpm": Key(60 / (2 * math.pi), NUM, 0, 1000,
                                     "bit speed above which it cuts (thesis: 1 rad/s)"),
    },
    "formation": {
        "compressive_strength_psi": Key(10000.0, NUM, 100, 1e6, "CSF", lo_open=True),
        "stiffness_lbf_per_in": Key(5e5, NUM, 1e2, 1e9,
                                    "bit/rock contact stiffness (assumed; not in the thesis)"),
    },
    "motor": {
        "lobes": Key("7/8", str, doc="rotor/stator lobes, e.g. '7/8' (i_m = 7/8)"),
        "stages": Key(3.7, NUM, 0.5, 20, "number of stages"),
        "max_differential_psi": Key(None, NUM, 10, 1e5,
                                    "stall differential pressure (default 270 psi per stage)"),
        "housing_od_in": Key(None, NUM, 1, 20, "D_h (default: the motor component's OD)"),
        "pitch_in": Key(None, NUM, 0.5, 200, "p_h (default: 2 × housing OD, typical)"),
        "efficiency": Key(0.8, NUM, 0.05, 1, "η in the torque formula"),
    },
    "rig": {
        "block_weight_lbf": Key(50000.0, NUM, 0, 1e7, "travelling block + hook + top drive"),
        "top_drive_inertia_lbm_ft2": Key(25000.0, NUM, 0, 1e8, "top-drive rotating inertia"),
        "max_hook_load_lbf": Key(1.0e6, NUM, 1, 1e8, "draw-works capacity (PI output limit)"),
        "top_drive_torque_limit_ftlbf": Key(40000.0, NUM, 1, 1e7, "top-drive torque limit"),
        "top_drive_no_load_torque_ftlbf": Key([], list, doc="[[rpm, ft·lbf], ...] the top "
                                              "drive's own torque turning no string (linear "
                                              "in rpm between points; none: 0): part of a "
                                              "measured surface torque"),
    },
    "damping": {  # C = α_c M + β_c K; the presets are in DAMPING_MODELS
        "model": Key("viscous", str, doc="damping preset: viscous (default: distributed "
                     "viscous drag, α_c 0.085 1/s, β_c 1e-4 s; docs/analysis.md) or thesis "
                     "(α_c = β_c = 0.01); rayleigh_* given explicitly win"),
        "rayleigh_alpha_per_s": Key(None, NUM, 0, 1e3, "α_c in C = α_c M + β_c K (default: "
                                    "from damping.model)"),
        "rayleigh_beta_s": Key(None, NUM, 0, 10, "β_c in C = α_c M + β_c K (default: from "
                               "damping.model)"),
    },
    "solver": {
        "dt_s": Key(0.001, NUM, 1e-6, 0.1, "Newmark time step", lo_open=True),
        "output_interval_s": Key(0.05, NUM, 1e-4, 100, "time-series output interval"),
        "control_interval_s": Key(0.01, NUM, 1e-4, 10, "controller sample time (PLC scan)"),
        "end_time_s": Key(None, NUM, 0, 1e7, "run length (default: last schedule row + 10 s)"),
        "max_iterations": Key(60, int, 1, 10000, "friction active-set iterations per step"),
        "refine_nonconverged": Key(True, bool, doc="take a run of non-converged steps at the "
                                   "finer dt that converges (false: stop with an error)"),
        "allow_long_run": Key(False, bool, doc="run even when the estimated cost is over the "
                              "budget (as drillsim run --force)"),
    },
    "controllers": {
        "hoist_bandwidth_rad_s": Key(2.0, NUM, 0.01, 100, "draw-works PI closed-loop bandwidth"),
        "top_drive_bandwidth_rad_s": Key(5.0, NUM, 0.01, 500, "top-drive PI bandwidth"),
        "hoist_kp": Key(None, NUM, 0, 1e12, "override the tuned draw-works kp [N/(m/s)]"),
        "hoist_ti_s": Key(None, NUM, 0, 1e6, "override the tuned draw-works Ti", lo_open=True),
        "max_wob_lbf": Key(None, NUM, 0, 1e7, "autodriller WOB limit on the block-speed set "
                           "point (absent: off)", lo_open=True),
        "max_motor_differential_psi": Key(None, NUM, 0, 1e5, "autodriller motor-ΔP limit, the "
                                          "stall guard (absent: off)", lo_open=True),
        "limit_bandwidth_rad_s": Key(0.2, NUM, 0.001, 10, "bandwidth of the autodriller's "
                                     "limit loops (on the string's axial stiffness)"),
        "top_drive_kp": Key(None, NUM, 0, 1e12, "override the tuned top-drive kp [N·m/(rad/s)]"),
        "top_drive_ti_s": Key(None, NUM, 0, 1e6, "override the tuned top-drive Ti", lo_open=True),
        "tool_face_dead_time_s": Key(None, NUM, 0, 1e4, "tool-face controller T_d"),
        "tool_face_time_constant_s": Key(None, NUM, 0, 1e4, "tool-face controller τ"),
        "tool_face_plant_gain": Key(1.0, NUM, 0.01, 10, "tool-face deg per deg of top-drive "
                                    "turn once settled, K (sliding: < 1)"),
        "tool_face_phase_margin_deg": Key(60.0, NUM, 1, 89, "phase margin the tool-face "
                                          "controller is designed for"),
        "tool_face_law": Key("predictor", str, doc="tool-face law: predictor (Smith "
                             "predictor) or wait (move and wait)"),
        "tool_face_gain": Key(None, NUM, 0, 10, "override the designed tool-face gain",
                              lo_open=True),
        "tool_face_settle_factor": Key(None, NUM, 0, 100, "override the designed wait "
                                       "(T_d + factor·τ)"),
        "tool_face_orient_overdrive": Key(1.0, NUM, 1, 10, "shaped orienting move of the "
                                          "predictor law: overdrive A (1: off)"),
        "tool_face_orient_threshold_deg": Key(30.0, NUM, 0, 180, "shape the orienting move "
                                              "only for a tool-face error above this"),
        "tool_face_reactive_feedforward": Key(False, bool, doc="predictor law: feed the motor "
                                              "ΔP forward as the reactive torque's coming "
                                              "tool-face turn (docs/tool_face_control.md)"),
    },
    "mwd": {
        "update_period_s": Key(20.0, NUM, 0, 1e4, "tool-face update period", lo_open=True),
        "latency_s": Key(5.0, NUM, 0, 1e4, "delay before an update arrives at surface"),
        "tool_face_offset_deg": Key(0.0, NUM, -360, 360, "scribe offset"),
    },
    "rocking": {  # control.rocking.TorqueRocking: tool-face controller → it → top drive
        "enabled": Key(False, bool, doc="torque rocking while the tool-face controller runs"),
        "turns_cw": Key(2.0, NUM, 0, 100, "top-drive swing clockwise of the centre [rev]"),
        "turns_ccw": Key(2.0, NUM, 0, 100, "top-drive swing counter-clockwise of it [rev]"),
        "speed_rpm": Key(10.0, NUM, 0, 200, "rocking speed", lo_open=True),
        "acceleration_rpm_per_s": Key(10.0, NUM, 0, 1000, "rocking acceleration",
                                      lo_open=True),
        "position_gain_per_s": Key(1.0, NUM, 0, 50,
                                   "angle correction of the swing (0: none) [1/s]"),
    },
    "autotune": {  # autotune.lateral: a lateral drilled stand by stand, tuned while drilling
        "enabled": Key(False, bool, doc="drill the case as a lateral, stand by stand "
                       "(drillsim run; docs/autotune.md), instead of its [schedule]"),
        "method": Key("auto", str, doc="tool-face tuning: auto (friction estimator + tuner "
                      "every stand), once (the tuner at the first stand, then kept), "
                      "analytical (thesis Eq. 57 τ, wave travel time, K 1) or operator "
                      "(hand-tuned τ by MD)"),
        "stands": Key(22, int, 1, 1000, "stands to drill"),
        "start_hole_depth_ft": Key(None, NUM, 1, 1e6, "hole depth at the first connection "
                                   "(default: well.hole_depth_ft)"),
        "stand_length_ft": Key(91.0, NUM, 10, 200, "stand length (three joints)"),
        "slide_length_ft": Key(20.0, NUM, 1, 200, "footage slid at the start of each stand "
                               "(the rest is rotated)"),
        "slide_rop_ft_per_h": Key(60.0, NUM, 1, 1000, "sliding ROP set point"),
        "rotate_rop_ft_per_h": Key(300.0, NUM, 1, 2000, "rotary drilling ROP set point"),
        "rotate_rpm": Key(60.0, NUM, 1, 300, "top-drive speed off bottom and rotary drilling"),
        "flow_gpm": Key(400.0, NUM, 0, 3000, "pump flow from the first pick-up on",
                        lo_open=True),
        "trip_speed_ft_per_h": Key(1800.0, NUM, 60, 10000, "pick-up / slack-off block speed"),
        "pick_up_ft": Key(20.0, NUM, 1, 200, "pick-up after the connection"),
        "connection_height_ft": Key(5.0, NUM, 0.5, 100, "bit off bottom at the connection"),
        "approach_ft": Key(1.0, NUM, 0.1, 100, "slack-off stops this far off bottom; on to "
                           "bottom at the sliding ROP"),
        "off_bottom_rotate_s": Key(40.0, NUM, 5, 3600, "rotating off bottom after the pick-up"),
        "setpoint_delay_s": Key(60.0, NUM, 0, 3600, "sliding on bottom before the tool-face "
                                "set point (from the nominal tag)"),
        "tool_face_targets_deg": Key([60.0, 300.0], list, doc="tool-face set points, one "
                                     "per stand in turn"),
        "prior_friction_cased": Key(0.2, NUM, 0, 2, "the estimator's prior, cased hole"),
        "prior_friction_open_hole": Key(0.3, NUM, 0, 2, "the estimator's prior, open hole"),
        "estimator_sample_s": Key(0.5, NUM, 0.01, 60, "the estimator's sampling interval"),
    },
    "schedule": {
        "columns": Key(["time_s", "rop_ft_per_h", "top_drive_rpm", "flow_gpm"], list,
                       doc="set-point columns (time_s first)"),
        "rows": Key([[0.0, 0.0, 0.0, 0.0]], list, doc="set points, held until the next row"),
        "file": Key(None, str, doc="a schedule CSV instead of columns/rows"),
    },
    "meta": {
        "title": Key("", str, doc="free text"),
        "description": Key("", str, doc="free text"),
        "thesis_reference": Key("", str, doc="which thesis experiment this case reproduces"),
    },
}
OPTIONAL_SECTIONS = {"motor"}
#: Damping presets (α_c [1/s], β_c [s]). ``viscous``: a distributed viscous torque per length
#: proportional to the local inertia (ρJ·α_c·θ̇; telegraph equation, wave front still at
#: √(G/ρ)), at the decay rate of Aarsnes & Shor (2018)'s field-validated torsional model, plus
#: a small stiffness part that leaves every mode of a ≥ 8 ft mesh underdamped (causal).
#: ``thesis``: the thesis's Rayleigh values.
DAMPING_MODELS: dict[str, tuple[float, float]] = {"viscous": (0.085, 1.0e-4),
                                                   "thesis": (0.01, 0.01)}


def _check_value(key: Key, value: Any, source: str, where: str) -> Any:
    if isinstance(value, bool) and key.kind is not bool:
        raise DrillsimError(f"expected {_kind_name(key.kind)}, got a boolean", source, where)
    if not isinstance(value, key.kind):
        raise DrillsimError(f"expected {_kind_name(key.kind)}, got {type(value).__name__} "
                            f"{value!r}", source, where)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            finite = math.isfinite(value)
        except OverflowError:  # a TOML integer beyond the float range
            raise DrillsimError("must be finite: integer too large", source, where) from None
        if not finite:
            raise DrillsimError(f"must be finite, got {value}", source, where)
        if key.lo is not None and (value < key.lo or (key.lo_open and value == key.lo)):
            op = ">" if key.lo_open else ">="
            raise DrillsimError(f"must be {op} {key.lo:g}, got {value:g}", source, where)
        if key.hi is not None and value > key.hi:
            raise DrillsimError(f"must be <= {key.hi:g}, got {value:g}", source, where)
        if key.kind == NUM:
            value = float(value)
    return value


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {"int": "a number", "float": "a number", "str": "a string", "list": "a list",
             "bool": "true/false"}
    return " or ".join(dict.fromkeys(names.get(k.__name__, k.__name__) for k in kinds))


@dataclass
class Case:
    """A validated case: ``values[section][key]`` in the file's oilfield units, plus where from."""

    values: dict[str, dict[str, Any]]
    source: str = "<inline>"
    folder: Path = field(default_factory=Path.cwd)
    sections_given: frozenset[str] = frozenset()

    def value(self, section: str, key: str) -> Any:
        return self.values[section][key]

    @property
    def has_motor(self) -> bool:
        return "motor" in self.sections_given

    def with_overrides(self, overrides: dict[str, Any]) -> Case:
        """A copy with ``{"section.key": value}`` replaced (validated like the file)."""
        raw = copy.deepcopy(self.raw_given)
        for dotted, value in overrides.items():
            section, _, key = dotted.partition(".")
            if not key:
                raise DrillsimError("override must be written section.key", where=dotted)
            raw.setdefault(section, {})[key] = value
        return parse_case(raw, self.source, self.folder)

    raw_given: dict[str, Any] = field(default_factory=dict)

    # A pickled Case carries the bytes of the files it names (survey, string, schedule), so
    # a worker on another machine (Dask, no shared filesystem) runs it without the client's
    # paths: unpickled where a file is missing or differs, the copy is written to a
    # content-addressed folder of the worker and the key points there.
    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_file_contents"] = _file_contents(self)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        files = state.pop("_file_contents", {})
        self.__dict__.update(state)
        for dotted, (original, data) in files.items():
            _localize(self, dotted, original, data)


#: Case keys that name files, with the kind of file (resources.resolve).
FILE_KEYS = (("well", "survey", "survey"), ("string", "components", "string"),
             ("schedule", "file", "schedule"))


def _file_contents(case: Case) -> dict[str, tuple[str, bytes]]:
    from drillsim.resources import resolve

    out = {}
    for section, key, kind in FILE_KEYS:
        name = case.values.get(section, {}).get(key)
        if isinstance(name, str):
            try:
                path = resolve(name, kind, case.folder)
                out[f"{section}.{key}"] = (str(path), path.read_bytes())
            except (DrillsimError, OSError):  # reported where it is loaded
                continue
    return out


def _localize(case: Case, dotted: str, original: str, data: bytes) -> None:
    """Point ``dotted`` at a local copy of ``data`` unless ``original`` holds exactly it."""
    import hashlib
    import os
    import tempfile

    try:
        if Path(original).read_bytes() == data:
            return
    except OSError:
        pass
    digest = hashlib.sha256(data).hexdigest()[:20]
    uid = os.getuid() if hasattr(os, "getuid") else 0
    local = Path(tempfile.gettempdir()) / f"drillsim-files-{uid}" / digest / Path(original).name
    if not local.is_file():
        local.parent.mkdir(parents=True, exist_ok=True)
        tmp = local.with_name(f".{local.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, local)
    section, key = dotted.split(".")
    case.values[section][key] = str(local)
    case.raw_given.setdefault(section, {})[key] = str(local)


def parse_case(raw: dict[str, Any], source: str = "<inline>", folder: Path | None = None) -> Case:
    """Check a parsed TOML mapping against SCHEMA and fill in defaults."""
    folder = folder or Path.cwd()
    values: dict[str, dict[str, Any]] = {}
    for section, content in raw.items():
        if section not in SCHEMA:
            raise DrillsimError(f"unknown section [{section}]; known: {', '.join(SCHEMA)}",
                                source, f"[{section}]")
        if not isinstance(content, dict):
            raise DrillsimError("must be a table", source, f"[{section}]")
        for key in content:
            if key not in SCHEMA[section]:
                known = ", ".join(SCHEMA[section])
                raise DrillsimError(f"unknown key; known keys of [{section}]: {known}",
                                    source, f"{section}.{key}")
    for section, keys in SCHEMA.items():
        given = raw.get(section, {})
        values[section] = {}
        for name, key in keys.items():
            if name in given:
                values[section][name] = _check_value(key, given[name], source,
                                                     f"{section}.{name}")
            else:
                values[section][name] = copy.deepcopy(key.default)
    if values["string"]["components"] is None:
        raise DrillsimError("a drill string is required (a CSV name or component tables)",
                            source, "string.components")
    sched = raw.get("schedule", {})
    if "file" in sched and ("rows" in sched or "columns" in sched):
        extra = "rows" if "rows" in sched else "columns"
        raise DrillsimError(f"schedule.file and schedule.{extra} together: give the set points "
                            "either in the CSV or inline, not both", source, "schedule.file")
    damping = values["damping"]
    if damping["model"] not in DAMPING_MODELS:
        raise DrillsimError(f"unknown damping model {damping['model']!r}; use one of "
                            f"{', '.join(DAMPING_MODELS)}", source, "damping.model")
    for name, preset in zip(("rayleigh_alpha_per_s", "rayleigh_beta_s"),
                            DAMPING_MODELS[damping["model"]], strict=True):
        if damping[name] is None:
            damping[name] = preset
    if values["friction"]["static_to_kinetic_ratio"] < 1.0:
        raise DrillsimError("must be >= 1", source, "friction.static_to_kinetic_ratio")
    return Case(values=values, source=source, folder=folder,
                sections_given=frozenset(raw), raw_given=copy.deepcopy(raw))


def load_case(name: str | Path) -> Case:
    """Read a case TOML (a path, or the name of a bundled example)."""
    path = resolve(name, "case")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except tomllib.TOMLDecodeError as exc:
        raise DrillsimError(f"not valid TOML ({exc})", str(path)) from None
    except UnicodeDecodeError as exc:
        line = exc.object[:exc.start].count(b"\n") + 1
        raise DrillsimError(f"not UTF-8 text ({exc.reason})", str(path), f"line {line}") from None
    return parse_case(raw, str(path), path.parent)


def schema_markdown() -> str:
    """The case-file reference (every key, its default and range) as a Markdown table."""
    lines = ["| key | default | range | meaning |", "|---|---|---|---|"]
    for section, keys in SCHEMA.items():
        for name, key in keys.items():
            rng = ""
            if key.lo is not None or key.hi is not None:
                lo = "" if key.lo is None else f"{'(' if key.lo_open else '['}{key.lo:g}"
                hi = "" if key.hi is None else f"{key.hi:g}]"
                rng = f"{lo}, {hi}"
            lines.append(f"| `{section}.{name}` | `{key.default!r}` | {rng} | {key.doc} |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- run planning

#: Cost budget of one run without ``--force`` / ``solver.allow_long_run``: string nodes ×
#: internal steps, and output rows (each held in memory until the CSV is written).
MAX_NODE_STEPS = 2e9
MAX_ROWS = 1_000_000
#: Throughput used for the time estimate [node-steps per second], below what the C engine
#: measured on a 2-core machine (13e6 for Appalachia's 276 nodes, 27e6 for 60,001 nodes), so
#: the estimate errs long.
NODE_STEPS_PER_S = 1e7
#: Memory per output row [bytes]: a dict of 21 floats measured 880 bytes (tracemalloc).
ROW_BYTES = 1000
#: A bit deeper than the last survey station by more than this [ft] needs extrapolation.
SURVEY_REACH_TOL_FT = 0.01


def input_files(case: Case) -> list[Path]:
    """The files a case reads: itself, its survey, string CSV and schedule CSV (those that
    resolve; a name that does not resolve is reported when it is loaded)."""
    from drillsim.resources import resolve

    files = [Path(case.source)] if Path(case.source).is_file() else []
    v = case.values
    refs = [(v["well"]["survey"], "survey"), (v["string"]["components"], "string"),
            (v["schedule"]["file"], "schedule")]
    for name, kind in refs:
        if isinstance(name, str):
            try:
                files.append(resolve(name, kind, case.folder))
            except DrillsimError:
                continue
    return files


def check_survey_reach(case: Case, bit_depth_m: float, survey_end_m: float,
                       survey: str) -> None:
    """A bit deeper than the survey's last station is an error unless
    ``well.extrapolate_survey`` asks for the straight-line extension."""
    from drillsim.units import FT

    over_ft = (bit_depth_m - survey_end_m) / FT
    if over_ft > SURVEY_REACH_TOL_FT and not case.value("well", "extrapolate_survey"):
        key = "string.bit_depth_ft" if case.value("string", "bit_depth_ft") is not None \
            else "string.components"
        raise DrillsimError(f"bit depth {bit_depth_m / FT:,.1f} ft is {over_ft:,.1f} ft below "
                            f"the last station of survey {survey!r} ({survey_end_m / FT:,.1f} "
                            "ft MD); extend the survey or set well.extrapolate_survey = true "
                            "(straight along the last tangent)", case.source, key)


@dataclass(frozen=True)
class RunPlan:
    """What ``drillsim run`` will do: times actually used [s], rows, cost estimate."""

    end_time_s: float
    control_interval_s: float
    output_interval_s: float
    steps: int
    rows: int
    node_steps: float
    notes: tuple[str, ...] = ()

    @property
    def estimated_wall_s(self) -> float:
        return self.node_steps / NODE_STEPS_PER_S

    @property
    def estimated_row_bytes(self) -> float:
        return self.rows * ROW_BYTES

    def cost_text(self) -> str:
        wall = self.estimated_wall_s
        t = f"{wall / 3600:.1f} h" if wall >= 3600 else f"{wall / 60:.1f} min" if wall >= 60 \
            else f"{wall:.0f} s"
        return (f"{self.node_steps:.3g} node-steps (estimated {t} at "
                f"{NODE_STEPS_PER_S:.0e} node-steps/s) and {self.rows:,} output rows "
                f"(~{self.estimated_row_bytes / 2**30:.2f} GiB in memory)")


def plan_run(case: Case, n_nodes: int, end_time_s: float | None, default_end_s: float,
             where: str = "--end-time") -> RunPlan:
    """Check the run length against the control, output and solver intervals.

    ``end_time_s`` (from the command line, or None for the case's) must lie in the case
    file's range (0, 1e7] s and hold at least one control interval and one output interval;
    an end time or output interval off the control grid is rounded to it, with a note that
    echoes the value actually used. Raises DrillsimError naming the key or option.
    """
    src = case.source
    h = case.value("solver", "control_interval_s")
    out_dt = case.value("solver", "output_interval_s")
    dt = case.value("solver", "dt_s")
    if end_time_s is None:
        end, where = default_end_s, "solver.end_time_s"
    else:
        end = float(end_time_s)
        try:
            _check_value(Key(None, NUM, 0, SCHEMA["solver"]["end_time_s"].hi, lo_open=True),
                         end, src, where)
        except DrillsimError as exc:
            raise DrillsimError(exc.rule + " [s] (the case file's range for "
                                "solver.end_time_s)", where=where) from None
    notes = []
    if end < h * (1 - 1e-9):
        raise DrillsimError(f"end time {end:g} s is shorter than one control interval "
                            f"(solver.control_interval_s = {h:g} s)", src, where)
    steps = max(1, round(end / h))
    if abs(steps * h - end) > 1e-9 * max(1.0, end):
        notes.append(f"end time {end:g} s is not a whole number of control intervals "
                     f"({h:g} s): simulating {steps * h:.9g} s")
    every = max(1, round(out_dt / h))
    if abs(every * h - out_dt) > 1e-9 * max(1.0, out_dt):
        notes.append(f"solver.output_interval_s = {out_dt:g} s is not a whole number of "
                     f"control intervals ({h:g} s): writing a row every {every * h:.9g} s")
    if steps < every:
        raise DrillsimError(f"end time {steps * h:g} s is shorter than the output interval "
                            f"({every * h:g} s): only the t = 0 row would be written", src,
                            where)
    if steps % every:
        notes.append(f"end time {steps * h:.9g} s is not a whole number of output intervals "
                     f"({every * h:.9g} s): the last row is at {(steps // every) * every * h:.9g}"
                     " s")
    substeps = max(1, math.ceil(h / dt - 1e-9))
    if abs(substeps * dt - h) > 1e-9 * h:
        notes.append(f"solver.control_interval_s = {h:g} s is not a whole number of "
                     f"solver.dt_s = {dt:g} s: internal steps of {h / substeps:.6g} s")
    return RunPlan(end_time_s=steps * h, control_interval_s=h, output_interval_s=every * h,
                   steps=steps, rows=steps // every + 1,
                   node_steps=float(n_nodes) * steps * substeps, notes=tuple(notes))


def check_budget(case: Case, plan: RunPlan, force: bool) -> None:
    """Over the cost budget (``MAX_NODE_STEPS`` or ``MAX_ROWS``) needs ``--force`` or
    ``solver.allow_long_run = true``; the message gives the estimated time and memory."""
    if force or case.value("solver", "allow_long_run"):
        return
    if plan.node_steps > MAX_NODE_STEPS or plan.rows > MAX_ROWS:
        keys = ("solver.end_time_s, string.element_length_ft, solver.dt_s"
                if plan.node_steps > MAX_NODE_STEPS else
                "solver.end_time_s, solver.output_interval_s")
        raise DrillsimError(f"this run is over the budget ({MAX_NODE_STEPS:.0e} node-steps, "
                            f"{MAX_ROWS:,} rows): {plan.cost_text()}; give --force or set "
                            "solver.allow_long_run = true to go on", case.source, keys)
