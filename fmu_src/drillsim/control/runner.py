"""Standalone closed loop: schedule → draw-works PI and top-drive PI (and the tool-face
controller when the schedule has a tool-face column) → drill string, all in one process.

The loop samples like a PLC: every ``solver.control_interval_s`` the controllers read the
plant's outputs and set the inputs, which the plant holds for that interval (internal Newmark
steps of ``solver.dt_s``). The FMU closed loop does the same at its communication step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from drillsim.case import Case
from drillsim.control.blocks import HoistPI, ToolFaceController, TopDrivePI
from drillsim.control.rocking import TorqueRocking, case_rocking
from drillsim.control.schedule import TOOL_FACE_ACTIVE, Schedule
from drillsim.control.toolface_design import ToolFaceDesign, design_from_case
from drillsim.control.tuning import RigTuning, reactive_gain_deg_per_pa, tune_limits, tune_rig
from drillsim.physics.model import build_model
from drillsim.physics.simulator import Simulation
from drillsim.physics.telemetry import MwdTelemetry
from drillsim.resources import resolve
from drillsim.timeseries import to_row


def case_schedule(case: Case) -> Schedule:
    """The case's set-point schedule (inline columns/rows, or a schedule CSV)."""
    sched = case.values["schedule"]
    if sched["file"] is not None:
        return Schedule.from_csv(resolve(sched["file"], "schedule", case.folder))
    return Schedule.from_table({"columns": sched["columns"], "rows": sched["rows"]},
                               source=case.source)


def _recorded(ports: dict[str, float | bool]) -> dict[str, float]:
    """Set points as a run row records them: the ``tool_face_setpoint_deg`` column is empty
    (NaN) while tool-face control is off (the CSV's "off", not a port value)."""
    out = {k: float(v) for k, v in ports.items() if k != TOOL_FACE_ACTIVE}
    if not ports[TOOL_FACE_ACTIVE]:
        out["tool_face_setpoint"] = math.nan
    return out


@dataclass
class RunResult:
    """Rows in oilfield units (``drillsim run`` columns), the final simulation and tuning."""

    rows: list[dict[str, float]]
    sim: Simulation
    tuning: RigTuning


class ClosedLoop:
    """Plant + rig controllers for one case; ``run()`` returns the time series."""

    def __init__(self, case: Case, dt: float | None = None):
        self.case = case
        self.sim = Simulation(build_model(case), dt=dt)
        self.schedule = case_schedule(case)
        self.tuning = tune_rig(self.sim.model, self.sim.static_hook_load_n)
        tn = self.tuning
        self.hoist = HoistPI(tn.hoist_kp, tn.hoist_ti_s, hook_load_bias_n=tn.hook_load_bias_n,
                             max_hook_load_n=tn.max_hook_load_n)
        limits = tune_limits(self.sim.model)  # the autodriller's WOB / motor-ΔP limits
        self.limits = limits if limits.enabled else None
        self.top_drive = TopDrivePI(tn.top_drive_kp, tn.top_drive_ti_s,
                                    torque_limit_nm=tn.torque_limit_nm)
        mwd = case.values["mwd"]
        self.telemetry = MwdTelemetry(mwd["update_period_s"], mwd["latency_s"],
                                      initial_deg=self.sim.tool_face_deg())
        self.tool_face: ToolFaceController | None = None
        self.tool_face_design: ToolFaceDesign | None = None
        if "tool_face_deg" in self.schedule.columns:
            self.tool_face_design = design_from_case(case)
            if case.value("controllers", "tool_face_reactive_feedforward"):
                self.tool_face_design = replace(
                    self.tool_face_design,
                    reactive_gain_deg_per_pa=reactive_gain_deg_per_pa(self.sim.model))
            self.tool_face = ToolFaceController.from_design(self.tool_face_design)
        # torque rocking between the tool-face controller and the top-drive PI ([rocking])
        self.rocking: TorqueRocking | None = case_rocking(case)
        self.control_dt = case.value("solver", "control_interval_s")
        self.output_dt = case.value("solver", "output_interval_s")
        end = case.value("solver", "end_time_s")
        self.end_time = end if end is not None else self.schedule.end_time_s + 10.0

    def run(self, end_time: float | None = None,
            progress: Callable[[float], None] | None = None) -> RunResult:
        """Simulate to ``end_time`` (s); ``progress(fraction)`` is called now and then."""
        end = self.end_time if end_time is None else end_time
        sim = self.sim
        h = self.control_dt
        n_steps = max(1, round(end / h))
        every = max(1, round(self.output_dt / h))
        out = sim.outputs()
        rows: list[dict[str, float]] = []
        inputs = {"hook_load": self.tuning.hook_load_bias_n, "top_drive_torque": 0.0,
                  "pump_flow": 0.0}
        mwd_deg = self.telemetry.step(0.0, out["tool_face"])
        sp = self.schedule.port_values(0.0)
        rows.append(to_row({"time": 0.0, **out, **inputs, **_recorded(sp),
                            "tool_face_mwd": mwd_deg}))
        for k in range(n_steps):
            t = k * h
            # the Schedule block's ports: "off" is tool_face_active, never a NaN
            sp = self.schedule.port_values(t)
            speed_sp = sp["top_drive_speed_setpoint"]
            angle = out["top_drive_angle"]  # rocking: the tool-face controller sees the centre
            if self.rocking is not None:
                angle = self.rocking.centre_angle_of(angle)
            if self.tool_face is not None:  # not active: no control, output 0
                speed_sp += self.tool_face.step(sp["tool_face_setpoint"], mwd_deg,
                                                angle, h,
                                                new_sample=self.telemetry.new_sample,
                                                active=bool(sp[TOOL_FACE_ACTIVE]),
                                                motor_differential_pa=out[
                                                    "motor_differential_pressure"])
            if self.rocking is not None:
                speed_sp = self.rocking.step(speed_sp, out["top_drive_angle"], h)
            v_sp = sp["block_velocity_setpoint"]
            if self.limits is not None:
                v_sp = self.limits.step(v_sp, out["wob"], out["motor_differential_pressure"], h)
            inputs["hook_load"] = self.hoist.step(v_sp, out["block_velocity"], h)
            inputs["top_drive_torque"] = self.top_drive.step(speed_sp, out["top_drive_speed"], h)
            inputs["pump_flow"] = sp["pump_flow"]
            out = sim.step(inputs["hook_load"], inputs["top_drive_torque"], inputs["pump_flow"], h)
            mwd_deg = self.telemetry.step(t + h, out["tool_face"])
            if (k + 1) % every == 0:
                rows.append(to_row({"time": t + h, **out, **inputs, **_recorded(sp),
                                    "top_drive_speed_setpoint": speed_sp,
                                    "tool_face_mwd": mwd_deg}))
            if progress is not None and k % 200 == 0:
                progress((k + 1) / n_steps)
        if progress is not None:
            progress(1.0)
        return RunResult(rows=rows, sim=sim, tuning=self.tuning)


def run_case(case: Case, end_time: float | None = None, dt: float | None = None,
             progress: Callable[[float], None] | None = None) -> RunResult:
    """Run a case's schedule in closed loop with the in-process controllers."""
    return ClosedLoop(case, dt=dt).run(end_time, progress)
