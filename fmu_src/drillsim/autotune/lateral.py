"""A long lateral drilled stand by stand, with the tool-face controller tuned while drilling.

**The stand** (:class:`LateralPlan`, the case's ``[autotune]`` keys; times from the start of the
stand, depths MD). A connection has just been made: the string is one stand longer, hanging
still at static equilibrium with the bit ``connection_height_ft`` off bottom (the plant is
built anew at that bit depth: the rig added a stand in the slips, the torque was released).
Then, as a driller runs it:

1. pumps on (``flow_gpm``, the motor turns the bit), 10 s;
2. pick up ``pick_up_ft`` at ``trip_speed_ft_per_h`` (the pick-up hook load);
3. stop; rotate off bottom at ``rotate_rpm`` for ``off_bottom_rotate_s`` (the free rotating
   torque), stop rotation, 5 s;
4. slack off at trip speed to ``approach_ft`` off bottom (the slack-off hook load);
5. go to bottom at ``slide_rop_ft_per_h`` and slide; ``setpoint_delay_s`` after the nominal
   tag the tool-face set point (``tool_face_targets_deg``, one per stand in turn) is set;
   the SCADA retunes the tool-face controller 1 s before (:data:`RETUNE_LEAD_S`);
6. after ``slide_length_ft`` drilled (nominal), rotate-drill the rest of the stand at
   ``rotate_rop_ft_per_h`` and ``rotate_rpm``, set point off;
7. pick up ``connection_height_ft`` and stop: the next connection.

The block-velocity set points are the driller's: the footage follows from them (on bottom the
draw-works PI holds the block speed and the bit drills at it), the next stand starts from the
hole depth the plant reached.

**The closed loop** is :class:`drillsim.control.runner.ClosedLoop` (plant, schedule, draw-works
and top-drive PI, MWD, tool-face controller), one per stand, by composition: the schedule it
reads is wrapped by :class:`ScadaClock`, which samples the plant's outputs every
``estimator_sample_s`` for the :class:`~drillsim.autotune.friction_estimator.FrictionEstimator`
(sensors ``top_element``: the plant's hook-load and torque ports) and calls the tuning at the
retune time; the tool-face controller is one object for the whole lateral (the SCADA's), handed
to each stand's loop and retuned in place. The draw-works PI is tuned for the bit
(:func:`drillsim.control.tuning.bit_damper_n_s_per_m`, as the slide study and the τ map).

**Tunings** are :data:`TuningSource` callables: given the :class:`StandContext` at the retune
time they return the FOPDT plant (K, T_d, τ) the controller is to be designed for, or None to
keep the current design. The controller is redesigned from it with
:func:`drillsim.control.toolface_design.design_tool_face` at the case's MWD timing and phase
margin. The friction truth (``friction.*`` of the case, e.g. ``friction.intervals``) is the
plant's and is never shown to a tuning unless the tuning is a study's reference.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from drillsim.analysis.kpi import kpis_from_columns
from drillsim.autotune.friction_estimator import Estimate, EstimatorSettings, FrictionEstimator
from drillsim.case import Case
from drillsim.control.blocks import ToolFaceController, wrap_angle_deg
from drillsim.control.runner import ClosedLoop
from drillsim.control.schedule import Schedule
from drillsim.control.toolface_design import FopdtPlant, ToolFaceDesign, design_tool_face
from drillsim.control.tuning import bit_damper_n_s_per_m
from drillsim.errors import DrillsimError
from drillsim.physics.model import build_model
from drillsim.units import FT, GPM

__all__ = ["METHODS", "RETUNE_LEAD_S", "LateralLoop", "LateralPlan", "LateralResult",
           "ScadaClock", "SlideRecord", "StandContext", "TunerSource", "TuningSource",
           "fmu_stand_schedule", "open_hole_mu", "stand_schedule", "summary_rows", "true_friction"]

#: The SCADA retunes the tool-face controller this long before the set point [s].
RETUNE_LEAD_S = 1.0
#: Seconds of pumps on before the pick-up, of stillness after rotation, after the last pick-up.
PUMPS_ON_S, PAUSE_S, END_PAUSE_S = 10.0, 5.0, 4.0
#: The ``autotune.method`` names (the tunings are built where they live: the tuner here, the
#: SCADA analytical and operator values in ``drillsim.studies.autotune``).
METHODS = ("auto", "once", "analytical", "operator")
COLUMNS = ["time_s", "rop_ft_per_h", "top_drive_rpm", "flow_gpm", "tool_face_deg"]


@dataclass(frozen=True)
class LateralPlan:
    """The ``[autotune]`` section: the lateral, the stand's phases and the estimator's prior
    (oilfield units as named; see the module docstring for each phase)."""

    method: str
    stands: int
    start_hole_depth_ft: float
    stand_length_ft: float
    slide_length_ft: float
    slide_rop_ft_per_h: float
    rotate_rop_ft_per_h: float
    rotate_rpm: float
    flow_gpm: float
    trip_speed_ft_per_h: float
    pick_up_ft: float
    connection_height_ft: float
    approach_ft: float
    off_bottom_rotate_s: float
    setpoint_delay_s: float
    tool_face_targets_deg: tuple[float, ...]
    prior_friction_cased: float
    prior_friction_open_hole: float
    estimator_sample_s: float

    @classmethod
    def from_case(cls, case: Case) -> LateralPlan:
        """The plan of a case with an ``[autotune]`` section (checked against the well)."""
        a = case.values["autotune"]
        if a["method"] not in METHODS:
            raise DrillsimError(f"unknown method {a['method']!r}; use one of "
                                f"{', '.join(METHODS)}", case.source, "autotune.method")
        if case.value("schedule", "file") is not None:
            raise DrillsimError("a lateral makes its own schedule, stand by stand: remove "
                                "schedule.file", case.source, "schedule.file")
        start = a["start_hole_depth_ft"]
        if start is None:
            start = case.value("well", "hole_depth_ft") or case.value("string", "bit_depth_ft")
        if start is None:
            raise DrillsimError("the lateral needs a start depth", case.source,
                                "autotune.start_hole_depth_ft")
        targets = a["tool_face_targets_deg"]
        if not targets or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                  and math.isfinite(x) for x in targets):
            raise DrillsimError("must be a non-empty list of finite angles [deg]", case.source,
                                "autotune.tool_face_targets_deg")
        plan = cls(method=a["method"], stands=int(a["stands"]),
                   start_hole_depth_ft=float(start),
                   stand_length_ft=a["stand_length_ft"], slide_length_ft=a["slide_length_ft"],
                   slide_rop_ft_per_h=a["slide_rop_ft_per_h"],
                   rotate_rop_ft_per_h=a["rotate_rop_ft_per_h"], rotate_rpm=a["rotate_rpm"],
                   flow_gpm=a["flow_gpm"], trip_speed_ft_per_h=a["trip_speed_ft_per_h"],
                   pick_up_ft=a["pick_up_ft"], connection_height_ft=a["connection_height_ft"],
                   approach_ft=a["approach_ft"], off_bottom_rotate_s=a["off_bottom_rotate_s"],
                   setpoint_delay_s=a["setpoint_delay_s"],
                   tool_face_targets_deg=tuple(float(x) % 360.0 for x in targets),
                   prior_friction_cased=a["prior_friction_cased"],
                   prior_friction_open_hole=a["prior_friction_open_hole"],
                   estimator_sample_s=a["estimator_sample_s"])
        if plan.slide_length_ft >= plan.stand_length_ft:
            raise DrillsimError(f"must be shorter than autotune.stand_length_ft "
                                f"({plan.stand_length_ft:g} ft)", case.source,
                                "autotune.slide_length_ft")
        if plan.approach_ft >= plan.connection_height_ft + plan.pick_up_ft:
            raise DrillsimError("must be below connection_height_ft + pick_up_ft",
                                case.source, "autotune.approach_ft")
        return plan

    @property
    def end_hole_depth_ft(self) -> float:
        """Nominal hole depth at the end of the lateral [ft]."""
        return self.start_hole_depth_ft + self.stands * self.stand_length_ft


@dataclass(frozen=True)
class StandTimes:
    """Nominal phase times of one stand [s from its start]."""

    pick_up_s: float
    rotate_s: float
    slack_off_s: float
    approach_s: float
    tag_s: float
    setpoint_s: float
    rotate_drill_s: float
    pick_up_end_s: float
    end_s: float

    @property
    def retune_s(self) -> float:
        return self.setpoint_s - RETUNE_LEAD_S


def stand_schedule(plan: LateralPlan, target_deg: float) -> tuple[list[list[float]], StandTimes]:
    """The driller's set points of one stand (schedule rows, ``COLUMNS``) and its times."""
    trip = plan.trip_speed_ft_per_h / 3600.0  # ft/s
    t_pu = PUMPS_ON_S
    t_rot = t_pu + plan.pick_up_ft / trip
    t_so = t_rot + plan.off_bottom_rotate_s + PAUSE_S
    so_ft = plan.pick_up_ft + plan.connection_height_ft - plan.approach_ft
    t_app = t_so + so_ft / trip
    t_tag = t_app + plan.approach_ft / plan.slide_rop_ft_per_h * 3600.0
    t_sp = t_tag + plan.setpoint_delay_s
    t_drill = t_tag + plan.slide_length_ft / plan.slide_rop_ft_per_h * 3600.0
    t_pu2 = t_drill + (plan.stand_length_ft - plan.slide_length_ft) \
        / plan.rotate_rop_ft_per_h * 3600.0
    t_end = t_pu2 + plan.connection_height_ft / trip
    if t_sp >= t_drill:
        raise DrillsimError("the set point would come after the slide: shorten "
                            "autotune.setpoint_delay_s or lengthen autotune.slide_length_ft",
                            where="autotune.setpoint_delay_s")
    q, v, rs, ro, rpm = (plan.flow_gpm, plan.trip_speed_ft_per_h, plan.slide_rop_ft_per_h,
                         plan.rotate_rop_ft_per_h, plan.rotate_rpm)
    nan = math.nan
    rows = [[0.0, 0.0, 0.0, q, nan], [t_pu, -v, 0.0, q, nan], [t_rot, 0.0, rpm, q, nan],
            [t_rot + plan.off_bottom_rotate_s, 0.0, 0.0, q, nan], [t_so, v, 0.0, q, nan],
            [t_app, rs, 0.0, q, nan], [t_sp, rs, 0.0, q, float(target_deg)],
            [t_drill, ro, rpm, q, nan], [t_pu2, -v, 0.0, q, nan], [t_end, 0.0, 0.0, q, nan]]
    times = StandTimes(t_pu, t_rot, t_so, t_app, t_tag, t_sp, t_drill, t_pu2,
                       t_end + END_PAUSE_S)
    return rows, times


def fmu_stand_schedule(plan: LateralPlan, target_deg: float, slide_s: float
                       ) -> tuple[list[list[float]], StandTimes]:
    """The first stand as the FMU system runs it (``drill_lateral_autotune.ssp``): the same
    set points without rotation (there the top drive's speed set point is the tool-face
    controller's alone: no rotating off bottom, no rotary drilling), ending ``slide_s`` after
    the set point with the block stopped."""
    rows, times = stand_schedule(plan, target_deg)
    kept = [[r[0], r[1], 0.0, r[3], r[4]] for r in rows if r[0] < times.rotate_drill_s]
    # the pause that rotated off bottom stays, still
    kept.append([times.setpoint_s + slide_s, 0.0, 0.0, plan.flow_gpm, math.nan])
    return kept, times


def true_friction(case: Case, md_ft: float) -> float:
    """The plant's open-hole (kinetic) friction factor at ``md_ft`` (the case's own rule)."""
    model = build_model(case)
    return float(model.friction_factors(np.array([md_ft * FT]))[0][0])


@dataclass
class StandContext:
    """What a tuning may use at the retune time of one stand (SI inside the objects, oilfield
    in the names)."""

    stand: int
    time_s: float  #: time since the start of the lateral
    stand_start_hole_ft: float  #: hole depth at the start of the stand (before it is drilled)
    bit_depth_ft: float  #: bit depth at the retune (on bottom, sliding)
    hole_depth_ft: float  #: hole depth at the retune
    slide_rop_ft_per_h: float  #: the driller's sliding ROP set point
    estimate: Estimate  #: the friction estimator's output now
    estimator: FrictionEstimator
    case: Case  #: the plant's case for this stand (truth: only for a study's reference)
    current: FopdtPlant | None  #: the plant the controller is designed for now (None: none yet)
    notes: dict[str, Any] = field(default_factory=dict)  #: what the tuning reports (recorded)


#: A tuning: StandContext → the FOPDT plant to design for (None: keep the current design).
TuningSource = Callable[[StandContext], FopdtPlant | None]


class ScadaClock:
    """The stand's :class:`~drillsim.control.schedule.Schedule`, as the loop reads it, with the
    SCADA's clock on it: at most every ``sample_s`` the plant's outputs and the flow set point
    go to ``on_sample(t, outputs, pump_flow)``; once at ``retune_s`` ``on_retune(t)`` is called.
    ClosedLoop reads the schedule at every control step, after the plant step that ended at t,
    so both see the plant as it is at t (causal)."""

    def __init__(self, schedule: Schedule, loop: ClosedLoop, sample_s: float,
                 on_sample: Callable[[float, dict[str, float], float], None],
                 retune_s: float, on_retune: Callable[[float], None]):
        self.schedule = schedule
        self.columns = schedule.columns
        self.end_time_s = schedule.end_time_s
        self._loop = loop
        self._sample_s = sample_s
        self._next = 0.0
        self._last = -math.inf
        self._on_sample = on_sample
        self._retune_s = retune_s
        self._on_retune: Callable[[float], None] | None = on_retune

    def port_values(self, t_s: float) -> dict[str, float | bool]:
        sp = self.schedule.port_values(t_s)
        if t_s > self._last and t_s >= self._next - 1e-9:
            self._last = t_s
            self._next = t_s + self._sample_s
            self._on_sample(t_s, self._loop.sim.outputs(), float(sp["pump_flow"]))
        if self._on_retune is not None and t_s >= self._retune_s - 1e-9:
            call, self._on_retune = self._on_retune, None
            call(t_s)
        return sp


@dataclass
class SlideRecord:
    """One stand: where, the tuning used for its slide, the slide KPIs, the friction estimate
    at the retune and at the end of the stand, against the truth."""

    stand: int
    hole_start_ft: float
    hole_end_ft: float
    slide_bit_depth_ft: float
    target_deg: float
    plant_gain: float
    dead_time_s: float
    time_constant_s: float
    retuned: bool
    controller_gain: float
    kpis: dict[str, float]
    mu_open: float  #: the estimate at the retune: newest zone (the stand drilled before)
    mu_open_sd: float
    zone_top_ft: float  #: that zone [ft MD]
    zone_bottom_ft: float
    mu_true_zone: float  #: the plant's friction, length-mean over that zone
    mu_cased: float
    mu_cased_sd: float
    mu_open_effective: float  #: length-mean of the estimated zones over the open hole
    mu_true_effective: float  #: the same of the plant's friction
    start_time_s: float
    simulated_s: float
    wall_s: float
    estimator_wall_s: float
    tuning_wall_s: float
    notes: dict[str, Any] = field(default_factory=dict)  #: the tuning's report

    def as_row(self) -> dict[str, Any]:
        row = {k: v for k, v in self.__dict__.items() if k not in ("kpis", "notes")}
        row.update(self.kpis)
        row.update({f"tuning_{k}": v for k, v in self.notes.items()})
        return row


@dataclass
class LateralResult:
    """The lateral: one record per stand, a 1 s trace, the final estimator."""

    records: list[SlideRecord]
    trace: list[dict[str, float]]
    estimator: FrictionEstimator
    plan: LateralPlan
    wall_s: float
    simulated_s: float
    zones_at_retune: list[list[tuple[float, float, float, float]]] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / max(self.wall_s, 1e-9)


class LateralLoop:
    """Drill ``plan.stands`` stands of a case's lateral (module docstring) with one tuning.

    ``case``: the plant (its ``friction.*`` is the truth), with an ``[autotune]`` section (or
    ``plan`` given); ``source``: the tuning; ``initial``: the plant the controller starts with
    (kept at stand 0 when ``source`` returns None there; without it the first tuning must give
    a plant). ``trace_s``: the trace's interval.
    """

    def __init__(self, case: Case, source: TuningSource, *, plan: LateralPlan | None = None,
                 initial: FopdtPlant | None = None,
                 estimator_settings: EstimatorSettings | None = None, trace_s: float = 1.0,
                 progress: Callable[[int, SlideRecord], None] | None = None):
        self.case = case
        self.plan = plan or LateralPlan.from_case(case)
        self.source = source
        self.initial = initial
        self.trace_s = trace_s
        self.progress = progress
        p = self.plan
        prior = case.with_overrides({
            "friction.cased": p.prior_friction_cased,
            "friction.open_hole": p.prior_friction_open_hole, "friction.intervals": [],
            "well.hole_depth_ft": p.start_hole_depth_ft,
            "string.bit_depth_ft": p.start_hole_depth_ft - p.connection_height_ft})
        settings = estimator_settings or EstimatorSettings(sensors="top_element")
        self.estimator = FrictionEstimator(prior, settings)
        self.controller: ToolFaceController | None = None
        self.design: ToolFaceDesign | None = None
        self._hoist_kp: float | None = None

    # ------------------------------------------------------------------ one stand
    def _stand_case(self, hole_ft: float, rows: list[list[float]], end_s: float,
                    plant: FopdtPlant) -> Case:
        over: dict[str, Any] = {
            "well.hole_depth_ft": hole_ft,
            "string.bit_depth_ft": hole_ft - self.plan.connection_height_ft,
            "schedule.columns": COLUMNS, "schedule.rows": rows,
            "solver.end_time_s": end_s,
            "controllers.tool_face_dead_time_s": plant.dead_time_s,
            "controllers.tool_face_time_constant_s": plant.time_constant_s,
            "controllers.tool_face_plant_gain": min(max(plant.gain, 0.01), 10.0)}
        if self._hoist_kp is not None:
            over["controllers.hoist_kp"] = self._hoist_kp
            over["controllers.hoist_ti_s"] = 1.0
        return self.case.with_overrides(over)

    def _design(self, plant: FopdtPlant) -> ToolFaceDesign:
        """The case's design for ``plant``, with the case's shaped orienting move."""
        ctl, mwd = self.case.values["controllers"], self.case.values["mwd"]
        design = design_tool_face(plant, mwd_period_s=mwd["update_period_s"],
                                  mwd_latency_s=mwd["latency_s"],
                                  phase_margin_deg=ctl["tool_face_phase_margin_deg"],
                                  law=ctl["tool_face_law"])
        return replace(design, orient_overdrive=float(ctl["tool_face_orient_overdrive"]),
                       orient_threshold_deg=float(ctl["tool_face_orient_threshold_deg"]))

    def _apply(self, plant: FopdtPlant) -> None:
        """Redesign the lateral's one tool-face controller in place (its ``retune``)."""
        assert self.controller is not None
        self.controller.retune(plant.gain, plant.dead_time_s, plant.time_constant_s)
        self.design = self.controller.design

    def run(self, stands: int | None = None) -> LateralResult:
        """Drill the lateral (``stands``: the first n only) and return the records."""
        p = self.plan
        n = p.stands if stands is None else min(int(stands), p.stands)
        began = time.perf_counter()
        hole_ft = p.start_hole_depth_ft
        t_total = 0.0
        records: list[SlideRecord] = []
        trace: list[dict[str, float]] = []
        zones_log: list[list[tuple[float, float, float, float]]] = []
        # before the first retune the controller knows no plant: a settled one (T_d = τ = 0,
        # K 1); it is inactive then (no set point), and the first tuning must give a plant
        plant_now = self.initial or FopdtPlant(0.0, 0.0, 1.0)
        for k in range(n):
            target = p.tool_face_targets_deg[k % len(p.tool_face_targets_deg)]
            rows, times = stand_schedule(p, target)
            case_k = self._stand_case(hole_ft, rows, times.end_s, plant_now)
            if self._hoist_kp is None:  # the draw-works PI tuned for the bit (not depth-bound)
                self._hoist_kp = bit_damper_n_s_per_m(build_model(case_k), p.flow_gpm * GPM)
                case_k = self._stand_case(hole_ft, rows, times.end_s, plant_now)
            stand_began = time.perf_counter()
            loop = ClosedLoop(case_k)
            if self.controller is None:  # designed like ClosedLoop's, redesignable (retune)
                self.design = self._design(plant_now)
                self.controller = ToolFaceController.from_design(self.design)
            loop.tool_face = self.controller  # the SCADA's controller, kept across stands
            self.controller.release_twist()  # the connection released the string's torque
            assert loop.tool_face_design is not None  # the stand schedule has a tool face
            # K_r of this stand's string, as ClosedLoop derived it from the case (0: off)
            self.controller.set_reactive_gain(loop.tool_face_design.reactive_gain_deg_per_pa)
            clock_t0 = t_total
            cost = {"est": 0.0, "tune": 0.0}
            info: dict[str, Any] = {}

            def on_sample(t: float, out: dict[str, float], flow: float,
                          clock_t0: float = clock_t0, cost: dict[str, float] = cost) -> None:
                c0 = time.perf_counter()
                self.estimator.add(clock_t0 + t, out["hook_load_measured"],
                                   out["surface_torque"], out["block_velocity"],
                                   out["top_drive_speed"], out["bit_depth"],
                                   out["hole_depth"], flow)
                cost["est"] += time.perf_counter() - c0

            def on_retune(t: float, k: int = k, hole_ft: float = hole_ft, case_k: Case = case_k,
                          loop: ClosedLoop = loop, cost: dict[str, float] = cost,
                          info: dict[str, Any] = info, clock_t0: float = clock_t0) -> None:
                c0 = time.perf_counter()
                est = self.estimator.estimate()
                out = loop.sim.outputs()
                ctx = StandContext(k, clock_t0 + t, hole_ft, out["bit_depth"] / FT,
                                   out["hole_depth"] / FT, p.slide_rop_ft_per_h, est,
                                   self.estimator, case_k,
                                   None if k == 0 and self.initial is None else
                                   self.design.plant if self.design else None)
                plant = self.source(ctx)
                info["notes"] = ctx.notes
                if plant is None and ctx.current is None:
                    raise DrillsimError("the tuning gave no (K, T_d, tau) for the first slide",
                                        self.case.source, "autotune.method")
                info["retuned"] = plant is not None
                if plant is not None:
                    self._apply(plant)
                info["est"] = est
                info["bit_ft"] = ctx.bit_depth_ft
                model = loop.sim.model
                shoe_ft = self.estimator.cased_bottom_m / FT
                info["mu_true_zone"] = _zone_truth(model, est.zone_top_m / FT,
                                                   est.zone_bottom_m / FT)
                info["mu_eff"] = open_hole_mu(self.estimator, ctx.hole_depth_ft)[0]
                info["mu_true_eff"] = _zone_truth(model, shoe_ft, ctx.hole_depth_ft)
                zones_log.append([(z.top_m / FT, z.bottom_m / FT, z.mu, z.sd)
                                  for z in self.estimator.zones()])
                cost["tune"] += time.perf_counter() - c0

            loop.schedule = ScadaClock(loop.schedule, loop, p.estimator_sample_s, on_sample,
                                       times.retune_s, on_retune)
            res = loop.run(times.end_s)
            wall = time.perf_counter() - stand_began
            cols = {c: [r[c] for r in res.rows] for c in res.rows[0]}
            kpis = kpis_from_columns(cols).as_dict()
            est = info["est"]
            hole_end = float(res.rows[-1]["hole_depth_ft"])
            assert self.design is not None
            plant_used = self.design.plant
            rec = SlideRecord(
                stand=k, hole_start_ft=hole_ft, hole_end_ft=hole_end,
                slide_bit_depth_ft=float(info.get("bit_ft", math.nan)), target_deg=target,
                plant_gain=plant_used.gain, dead_time_s=plant_used.dead_time_s,
                time_constant_s=plant_used.time_constant_s,
                retuned=bool(info.get("retuned", False)), controller_gain=self.design.gain,
                kpis=kpis, mu_open=est.mu_open, mu_open_sd=est.mu_open_sd,
                zone_top_ft=est.zone_top_m / FT, zone_bottom_ft=est.zone_bottom_m / FT,
                mu_true_zone=info["mu_true_zone"], mu_cased=est.mu_cased,
                mu_cased_sd=est.mu_cased_sd, mu_open_effective=info["mu_eff"],
                mu_true_effective=info["mu_true_eff"], start_time_s=t_total,
                simulated_s=times.end_s, wall_s=wall, estimator_wall_s=cost["est"],
                tuning_wall_s=cost["tune"], notes=dict(info.get("notes", {})))
            records.append(rec)
            every = max(1, round(self.trace_s / (res.rows[1]["time_s"] - res.rows[0]["time_s"])))
            for r in res.rows[::every]:
                sp = r["tool_face_setpoint_deg"]
                trace.append({"time_s": t_total + r["time_s"], "stand": k,
                              "hole_depth_ft": r["hole_depth_ft"],
                              "bit_depth_ft": r["bit_depth_ft"],
                              "tool_face_deg": r["tool_face_deg"],
                              "tool_face_setpoint_deg": sp,
                              "tool_face_error_deg": (wrap_angle_deg(r["tool_face_deg"] - sp)
                                                      if math.isfinite(sp) else math.nan),
                              "wob_lbf": r["wob_lbf"], "hook_load_lbf": r["hook_load_lbf"],
                              "surface_torque_ftlbf": r["surface_torque_ftlbf"]})
            t_total += times.end_s
            hole_ft = hole_end
            plant_now = plant_used
            if self.progress is not None:
                self.progress(k, rec)
        return LateralResult(records, trace, self.estimator, p, time.perf_counter() - began,
                             t_total, zones_log)


def _zone_truth(model: Any, top_ft: float, bottom_ft: float) -> float:
    """Length-mean of a Model's (kinetic) friction factor over [top, bottom] ft MD."""
    if not (math.isfinite(top_ft) and math.isfinite(bottom_ft)) or bottom_ft <= top_ft:
        return math.nan
    edges = np.linspace(top_ft, bottom_ft, 201)
    md = 0.5 * (edges[1:] + edges[:-1])
    return float(np.mean(model.friction_factors(md * FT)[0]))


def open_hole_mu(estimator: FrictionEstimator, hole_depth_ft: float) -> tuple[float, float]:
    """The estimated open-hole friction as one factor: the length-mean of the estimator's
    zones from the deepest shoe to ``hole_depth_ft`` (the τ map is computed at a uniform
    open-hole factor; the sliding string's torsional drag sums over the whole lateral), with
    the newest zone's 1σ (the least known part) [-]."""
    zones = estimator.zones()
    bottom = hole_depth_ft * FT
    num = den = 0.0
    for i, z in enumerate(zones):
        b = bottom if i == len(zones) - 1 else min(z.bottom_m, bottom)
        if b > z.top_m:
            num += z.mu * (b - z.top_m)
            den += b - z.top_m
    mu = num / den if den > 0 else zones[-1].mu
    return float(mu), float(zones[-1].sd)


class TunerSource:
    """The ``auto`` and ``once`` tunings: the :class:`~drillsim.autotune.tuner.ToolFaceTuner`
    fed at each retune with the hole depth, the sliding ROP set point and the friction
    estimate (:func:`open_hole_mu`); a publication (hysteresis) retunes the controller.
    ``once``: only the first stand's values, then never again (tuned once and left).
    ``friction``: ``"mean"`` (default, :func:`open_hole_mu`) or ``"newest"`` (the newest
    zone's factor, as the FMU system wires ``mu_open``) for the map; ``profile``: also hand
    the estimator's zones to the tuner, for its slide tests on the updated model."""

    def __init__(self, tuner: Any, once: bool = False, friction: str = "mean",
                 profile: bool = False):
        if friction not in ("mean", "newest"):
            raise DrillsimError(f"friction must be mean or newest, got {friction!r}",
                                where="TunerSource")
        self.profile = bool(profile)
        self.tuner = tuner
        self.once = once
        self.friction = friction
        self.calls = 0

    def __call__(self, ctx: StandContext) -> FopdtPlant | None:
        self.calls += 1
        if self.once and self.calls > 1:
            ctx.notes.update({"source": "kept"})
            return None
        est = ctx.estimate
        mu, sd = (open_hole_mu(ctx.estimator, ctx.hole_depth_ft) if self.friction == "mean"
                  else (est.mu_open, est.mu_open_sd))
        zones = ([(z.top_m, z.bottom_m, z.mu) for z in ctx.estimator.zones()]
                 if self.profile else None)
        out = self.tuner.update(ctx.time_s, ctx.bit_depth_ft * FT, ctx.hole_depth_ft * FT,
                                ctx.slide_rop_ft_per_h * FT / 3600.0, mu, est.mu_cased, sd,
                                est.mu_cased_sd, open_hole_zones=zones)
        ctx.notes.update({"source": out.source, "published": out.published,
                          "outside": out.outside, "mu_open": out.mu_open,
                          "candidate_time_constant_s": out.candidate["time_constant_s"],
                          "tests_done": out.tests_done, "tests_failed": out.tests_failed,
                          "retunes": out.retunes, "message": out.message})
        if not math.isfinite(out.time_constant_s) or (not out.published
                                                       and ctx.current is not None):
            return None
        return FopdtPlant(out.dead_time_s, out.time_constant_s, out.plant_gain)


def summary_rows(records: Sequence[SlideRecord]) -> list[dict[str, Any]]:
    """One flat row per stand (for CSV)."""
    return [r.as_row() for r in records]
