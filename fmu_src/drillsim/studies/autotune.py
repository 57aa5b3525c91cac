"""Study ``autotune``: 2,000 ft of lateral drilled stand by stand (the bundled case
``drill_lateral_autotune``, :mod:`drillsim.autotune.lateral`) with four tool-face tunings on
the same scenario, and the bars of issue 17.

**Tunings** (``autotune.method``, :func:`tuning_source`):

* ``auto`` — the friction estimator (:mod:`drillsim.autotune.friction_estimator`) learns at
  every connection; the tuner (:class:`drillsim.autotune.tuner.ToolFaceTuner`) runs the
  simulator's own slide step test on the updated model at each connection (``"inline"``:
  the case's string at the hole depth, the estimated cased factor and open-hole profile, the
  sliding ROP set point, the case's time step, 900 s observed; ``TEST_DEPTH_FT``), and
  corrects the bundled τ map ``appalachia_slide`` (read at the length-mean of the zones,
  :func:`drillsim.autotune.lateral.open_hole_mu`) by it; a publication retunes the
  controller;
* ``once`` — the same at the first stand, then left;
* ``analytical`` — the SCADA estimate of :mod:`drillsim.studies.slide_study`: τ of thesis
  Eq. 57 from the string delta torque of an off-bottom speed run on the plant at each
  connection, T_d the torsional wave travel time, K = 1;
* ``operator`` — the operators' hand-tuned τ by MD (``slide_study.field_time_constant_s``),
  T_d the wave travel time, K = 1.

**τ identified** (the reference of the plot): :func:`drillsim.analysis.slide_test.
slide_step_test` on the plant — the case's true friction profile — with the bit on bottom at
``IDENTIFIED_MD_FT``, at the sliding ROP and flow of the lateral (5 ms step, 900 s observed,
as the τ map).

**Bars** (numbers fixed here before any run): the newest zone's friction estimate within
``MU_TOLERANCE`` of the truth after the first stand drilled in each true zone; over the last
``LAST_FT`` of the lateral the auto-tuned slides' tool-face error std (pooled, time-weighted)
at least ``STD_REDUCTION`` below the tuned-once ones, and every auto-tuned slide there
oriented within ``ORIENT_MWD_UPDATES`` MWD update periods (time to orient ≤ 2 × period); each
variant's lateral in at most ``WALL_BUDGET_S`` of wall time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drillsim.autotune.lateral import (
    LateralLoop,
    LateralPlan,
    StandContext,
    TunerSource,
    TuningSource,
    summary_rows,
)
from drillsim.case import Case, load_case
from drillsim.control.toolface_design import FopdtPlant
from drillsim.errors import DrillsimError
from drillsim.units import FT

__all__ = ["CASE", "VARIANTS", "bars", "identify", "run_variant", "study_autotune",
           "tuning_source"]

CASE = "drill_lateral_autotune"
TAU_MAP = "appalachia_slide"
VARIANTS = ("auto", "once", "analytical", "operator")
IDENTIFIED_MD_FT = (6200.0, 6800.0, 7400.0, 7900.0)
MU_TOLERANCE = 0.03
LAST_FT = 1000.0
STD_REDUCTION = 0.30
ORIENT_MWD_UPDATES = 2
WALL_BUDGET_S = 900.0
#: Re-test on the updated model once the hole is this much deeper (half a stand: every stand).
TEST_DEPTH_FT = 45.0
COLORS = {"auto": "tab:blue", "once": "tab:orange", "analytical": "tab:red",
          "operator": "tab:green"}


def analytical_plant(ctx: StandContext) -> FopdtPlant:
    """The SCADA's (K, T_d, τ) at a connection: thesis Eq. 57 τ from the string delta torque
    of an off-bottom speed run on the plant as it is at this stand, the wave travel time, K 1
    (as ``slide_study.tunings``' ``analytical``)."""
    from drillsim.analysis.step_test import step_test
    from drillsim.studies.slide_study import wave_travel_time_s

    res = step_test(ctx.case, "speed", fit=False)
    ctx.notes["source"] = "analytical"
    return FopdtPlant(wave_travel_time_s(ctx.case), res.analytical_time_constant_s, 1.0)


def operator_plant(ctx: StandContext) -> FopdtPlant:
    """The operators' values: hand-tuned τ at the bit depth, the wave travel time, K 1."""
    from drillsim.studies.slide_study import field_time_constant_s, wave_travel_time_s

    ctx.notes["source"] = "operator"
    return FopdtPlant(wave_travel_time_s(ctx.case), field_time_constant_s(ctx.bit_depth_ft),
                      1.0)


def tuning_source(method: str, plan: LateralPlan, case: Case) -> TuningSource:
    """The tuning of ``autotune.method`` for the lateral of ``case`` (module docstring)."""
    if method in ("auto", "once"):
        from drillsim.autotune.tuner import ToolFaceTuner, TunerSettings

        settings = TunerSettings(prior_mu_open=plan.prior_friction_open_hole,
                                 prior_mu_cased=plan.prior_friction_cased,
                                 default_rop_m_s=plan.slide_rop_ft_per_h * FT / 3600.0,
                                 background="inline", test_depth_m=TEST_DEPTH_FT * FT,
                                 test_dt_s=float(case.value("solver", "dt_s")))
        return TunerSource(ToolFaceTuner(TAU_MAP, settings, case=case), once=method == "once",
                           profile=True)
    if method == "analytical":
        return analytical_plant
    if method == "operator":
        return operator_plant
    raise DrillsimError(f"unknown method {method!r}; use one of {', '.join(VARIANTS)}",
                        where="autotune.method")


def run_lateral(case: Case, stands: int | None = None, progress: Any = None) -> Any:
    """Drill a case's lateral with the tuning of its ``autotune.method``."""
    plan = LateralPlan.from_case(case)
    return LateralLoop(case, tuning_source(plan.method, plan, case), plan=plan,
                       progress=progress).run(stands)


def run_variant(case: Case | str, method: str, stands: int | None = None) -> dict[str, Any]:
    """One variant's lateral (worker function): per-stand rows, the trace, the zones at
    each retune, wall and simulated time."""
    case = load_case(case) if isinstance(case, str) else case
    case = case.with_overrides({"autotune.method": method})
    began = time.perf_counter()
    try:
        res = run_lateral(case, stands)
    except Exception as exc:  # report the failing variant and keep the others
        return {"method": method, "error": f"{type(exc).__name__}: {exc}",
                "wall_s": time.perf_counter() - began}
    return {"method": method, "rows": summary_rows(res.records), "trace": res.trace,
            "zones": res.zones_at_retune, "wall_s": res.wall_s,
            "simulated_s": res.simulated_s, "real_time_factor": res.real_time_factor}


def identify(case: Case | str, md_ft: float) -> dict[str, Any]:
    """τ identified on the plant at ``md_ft`` (module docstring; worker function)."""
    from drillsim.analysis.slide_test import slide_step_test

    case = load_case(case) if isinstance(case, str) else case
    plan = LateralPlan.from_case(case)
    began = time.perf_counter()
    try:
        res = slide_step_test(case.with_overrides({"string.bit_depth_ft": md_ft,
                                                   "well.hole_depth_ft": md_ft}),
                              rop_ft_per_h=plan.slide_rop_ft_per_h, flow_gpm=plan.flow_gpm,
                              dt=0.005, observe_s=900.0)
        row = {"md_ft": md_ft, **res.summary()}
    except Exception as exc:
        row = {"md_ft": md_ft, "error": f"{type(exc).__name__}: {exc}"}
    row["wall_s"] = time.perf_counter() - began
    return row


def _pooled(rows: Sequence[dict[str, Any]]) -> tuple[float, float]:
    """(pooled time-weighted mean, std) of the tool-face error over slides [deg]."""
    w = np.array([r["sliding_time_s"] for r in rows], dtype=float)
    m = np.array([r["tool_face_error_mean_deg"] for r in rows], dtype=float)
    s = np.array([r["tool_face_error_std_deg"] for r in rows], dtype=float)
    ok = np.isfinite(m) & np.isfinite(s) & (w > 0)
    if not ok.any():
        return math.nan, math.nan
    w, m, s = w[ok], m[ok], s[ok]
    mean = float(np.sum(w * m) / np.sum(w))
    return mean, float(math.sqrt(np.sum(w * (s * s + (m - mean) ** 2)) / np.sum(w)))


def true_zones(case: Case, plan: LateralPlan) -> list[tuple[float, float, float]]:
    """The plant's open-hole friction zones along the lateral [(top ft, bottom ft, μ)]:
    where the factor changes between the start and the nominal end of the lateral."""
    from drillsim.physics.model import build_model

    model = build_model(case)
    md = np.arange(plan.start_hole_depth_ft, plan.end_hole_depth_ft + 1.0, 1.0)
    mu = model.friction_factors(md * FT)[0]
    zones, top = [], md[0]
    for i in range(1, md.size):
        if mu[i] != mu[i - 1]:
            zones.append((float(top), float(md[i]), float(mu[i - 1])))
            top = md[i]
    zones.append((float(top), float(md[-1]), float(mu[-1])))
    return zones


def bars(results: dict[str, dict[str, Any]], case: Case, plan: LateralPlan) -> dict[str, Any]:
    """The issue's bars from the variants' results (module docstring)."""
    out: dict[str, Any] = {}
    auto = results.get("auto", {}).get("rows", [])
    friction = []
    for top, bottom, mu in true_zones(case, plan):
        first = next((r for r in auto if r["zone_top_ft"] >= top - 1e-6
                      and r["zone_bottom_ft"] <= bottom + 1e-6
                      and r["zone_top_ft"] >= plan.start_hole_depth_ft - 1e-6), None)
        if first is None:
            friction.append({"zone_top_ft": top, "zone_bottom_ft": bottom, "mu_true": mu,
                             "stand": None, "mu_estimate": math.nan, "error": math.nan,
                             "met": False})
            continue
        err = first["mu_open"] - mu
        friction.append({"zone_top_ft": top, "zone_bottom_ft": bottom, "mu_true": mu,
                         "stand": first["stand"], "mu_estimate": first["mu_open"],
                         "mu_sd": first["mu_open_sd"], "error": err,
                         "met": abs(err) <= MU_TOLERANCE})
    out["friction"] = friction
    limit = plan.end_hole_depth_ft - LAST_FT
    last = {m: [r for r in res.get("rows", []) if r["slide_bit_depth_ft"] >= limit]
            for m, res in results.items()}
    out["last_std_deg"] = {m: _pooled(rows)[1] for m, rows in last.items()}
    out["last_slides"] = {m: len(rows) for m, rows in last.items()}
    a, o = out["last_std_deg"].get("auto", math.nan), out["last_std_deg"].get("once", math.nan)
    out["std_reduction"] = 1.0 - a / o if math.isfinite(a) and math.isfinite(o) and o > 0 \
        else math.nan
    period = float(case.value("mwd", "update_period_s"))
    out["orient_limit_s"] = ORIENT_MWD_UPDATES * period
    out["orient_s"] = {m: [r["time_to_orient_s"] for r in rows] for m, rows in last.items()}
    out["orient_met"] = {m: bool(v) and all(math.isfinite(x) and x <= out["orient_limit_s"]
                                            for x in v) for m, v in out["orient_s"].items()}
    out["wall_s"] = {m: res.get("wall_s", math.nan) for m, res in results.items()}
    return out


def plot(results: dict[str, dict[str, Any]], identified: Sequence[dict[str, Any]],
         case: Case, plan: LateralPlan, path: Path) -> None:
    """Friction estimate vs truth, τ used vs τ identified, and the error std per slide,
    along the lateral."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drillsim.timeseries import atomic_write

    fig, axes = plt.subplots(3, 1, figsize=(10, 10), sharex=True)
    ax = axes[0]
    zones = true_zones(case, plan)
    for i, (top, bottom, mu) in enumerate(zones):
        ax.plot([top, bottom], [mu, mu], "k-", lw=2, label="true (open hole)" if i == 0 else None)
    auto = results.get("auto", {}).get("rows", [])
    if auto:
        mid = [0.5 * (r["zone_top_ft"] + r["zone_bottom_ft"]) for r in auto]
        ax.errorbar(mid, [r["mu_open"] for r in auto], yerr=[r["mu_open_sd"] for r in auto],
                    fmt="o", ms=4, color="tab:blue", capsize=2,
                    label="estimate: newest zone (the last stand), at each connection")
        ax.plot([r["hole_start_ft"] for r in auto], [r["mu_open_effective"] for r in auto],
                "s--", ms=3, color="tab:purple", label="estimate: open-hole mean (to the tuner)")
        ax.plot([r["hole_start_ft"] for r in auto], [r["mu_true_effective"] for r in auto],
                ":", color="k", label="true: open-hole mean")
    ax.set_ylabel("open-hole friction factor [-]")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    ax = axes[1]
    for m, res in results.items():
        rows = res.get("rows", [])
        if rows:
            ax.step([r["hole_start_ft"] for r in rows], [r["time_constant_s"] for r in rows],
                    where="post", color=COLORS[m], label=f"τ used: {m}")
    ok = [r for r in identified if math.isfinite(float(r.get("time_constant_s", math.nan)))]
    if ok:
        ax.plot([r["md_ft"] for r in ok], [r["time_constant_s"] for r in ok], "k*", ms=10,
                label="τ identified (slide step test on the true friction)")
    ax.set_yscale("log")
    ax.set_ylabel("τ [s]")
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    ax.grid(alpha=0.3, which="both")
    ax = axes[2]
    for m, res in results.items():
        rows = res.get("rows", [])
        if rows:
            ax.plot([r["slide_bit_depth_ft"] for r in rows],
                    [r["tool_face_error_std_deg"] for r in rows], "o-", ms=3, color=COLORS[m],
                    label=m)
    ax.axvline(plan.end_hole_depth_ft - LAST_FT, color="k", ls="--", lw=0.8)
    ax.set_ylabel("tool-face error std per slide [deg]")
    ax.set_xlabel("hole depth [ft MD]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    plt.close(fig)


def compare(case: Case | str = CASE, stands: int | None = None, executor: Any = None,
            variants: Sequence[str] = VARIANTS,
            identify_md_ft: Sequence[float] = IDENTIFIED_MD_FT
            ) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    """(results by variant, τ identified rows); ``executor`` runs them side by side."""
    case = load_case(case) if isinstance(case, str) else case
    tasks: list[tuple[Any, tuple[Any, ...]]] = [(run_variant, (case, m, stands))
                                                 for m in variants]
    tasks += [(identify, (case, md)) for md in identify_md_ft]
    if executor is None:
        done = [fn(*a) for fn, a in tasks]
    else:
        done = [f.result() for f in [executor.submit(fn, *a) for fn, a in tasks]]
    results = {d["method"]: d for d in done[:len(variants)]}
    return results, list(done[len(variants):])


ROW_COLUMNS = ["method", "stand", "hole_start_ft", "hole_end_ft", "slide_bit_depth_ft",
               "target_deg", "plant_gain", "dead_time_s", "time_constant_s", "retuned",
               "controller_gain", "time_to_orient_s", "tool_face_error_mean_deg",
               "tool_face_error_std_deg", "within_15_deg_pct", "within_30_deg_pct",
               "sliding_rop_ft_per_h", "slide_footage_ft", "corrections", "moves",
               "sliding_time_s", "mu_open", "mu_open_sd", "zone_top_ft", "zone_bottom_ft",
               "mu_true_zone", "mu_cased", "mu_cased_sd", "mu_open_effective",
               "mu_true_effective", "simulated_s", "wall_s", "estimator_wall_s",
               "tuning_wall_s", "tuning_source", "tuning_published", "tuning_outside"]


def study_autotune(folder: Path, ctx: Any, stands: int | None = None) -> Any:
    """Study ``autotune`` (registered in :mod:`drillsim.studies`); ``stands``: a shortened
    lateral (the first n stands)."""
    from drillsim.studies.report import Report, _f
    from drillsim.timeseries import write_csv

    case = load_case(CASE)
    plan = LateralPlan.from_case(case)
    results, identified = compare(case, stands, ctx.executor())
    rows = [{"method": m, **r} for m, res in results.items() for r in res.get("rows", [])]
    path = folder / "autotune_stands.csv"
    write_csv(path, rows, ROW_COLUMNS)
    id_cols = ["md_ft", "dead_time_s", "time_constant_s", "plant_gain", "valid",
               "invalid_reason", "wall_s", "error"]
    id_path = folder / "autotune_identified.csv"
    write_csv(id_path, identified, id_cols)
    png = folder / "autotune.png"
    plot(results, identified, case, plan, png)
    b = bars(results, case, plan)
    failed = {m: r["error"] for m, r in results.items() if "error" in r}
    n = stands or plan.stands
    obs = [f"{n} stands of {plan.stand_length_ft:g} ft from {plan.start_hole_depth_ft:,.0f} ft "
           f"(nominal end {plan.start_hole_depth_ft + n * plan.stand_length_ft:,.0f} ft); "
           "simulated " + ", ".join(
               f"{m} {_f(r.get('simulated_s', math.nan) / 3600.0, 1)} h in "
               f"{_f(r.get('wall_s', math.nan), 0)} s wall (RTF "
               f"{_f(r.get('real_time_factor', math.nan), 0)})" for m, r in results.items())
           + "."]
    for z in b["friction"]:
        obs.append(f"True zone {z['zone_top_ft']:,.0f}–{z['zone_bottom_ft']:,.0f} ft, μ "
                   f"{z['mu_true']:.2f}: first stand drilled in it learnt at stand "
                   f"{z['stand']}: estimate {_f(z['mu_estimate'], 3)} (error "
                   f"{_f(z['error'], 3)}).")
    obs.append("Last 1,000 ft: pooled tool-face error std " + ", ".join(
        f"{m} {_f(v, 1)}° ({b['last_slides'][m]} slides)" for m, v in b["last_std_deg"].items())
        + f"; auto vs once: {_f(100 * b['std_reduction'], 0)} % lower.")
    obs.append(f"Time to orient in the last 1,000 ft (limit {b['orient_limit_s']:g} s = "
               f"{ORIENT_MWD_UPDATES} MWD updates): " + "; ".join(
                   f"{m} " + ", ".join(_f(x, 0) for x in v) for m, v in b["orient_s"].items())
               + " s.")
    ok_id = [r for r in identified if "error" not in r]
    obs.append("τ identified (slide step test, true friction): " + ", ".join(
        f"{r['md_ft']:,.0f} ft {_f(r.get('time_constant_s'), 0)} s (T_d "
        f"{_f(r.get('dead_time_s'), 0)} s, K {_f(r.get('plant_gain'), 2)})" for r in ok_id)
        + ".")
    if failed:
        obs.append("Failed: " + "; ".join(f"{m}: {e}" for m, e in failed.items()))
    checks = [(f"friction estimate within ±{MU_TOLERANCE:g} after the first stand in every "
               "true zone", bool(b["friction"]) and all(z["met"] for z in b["friction"])),
              (f"auto-tuned tool-face error std over the last {LAST_FT:,.0f} ft at least "
               f"{100 * STD_REDUCTION:.0f} % below tuned-once",
               math.isfinite(b["std_reduction"]) and b["std_reduction"] >= STD_REDUCTION),
              (f"auto-tuned slides in the last {LAST_FT:,.0f} ft orient within "
               f"{ORIENT_MWD_UPDATES} MWD updates", bool(b["orient_met"].get("auto"))),
              (f"every variant's lateral within {WALL_BUDGET_S / 60:.0f} min of wall time",
               all(math.isfinite(w) and w <= WALL_BUDGET_S for w in b["wall_s"].values())),
              ("no variant failed", not failed)]
    return Report(
        "autotune", "Auto-tuning while drilling: a 2,000 ft lateral stand by stand",
        f"`drill_lateral_autotune`: the Appalachia lateral from {plan.start_hole_depth_ft:,.0f} "
        f"ft, {plan.stands} stands of {plan.stand_length_ft:g} ft (pick-up, rotate off bottom, "
        f"slack-off, slide {plan.slide_length_ft:g} ft at {plan.slide_rop_ft_per_h:g} ft/h to "
        "a tool face of " + "°/".join(f"{x:g}" for x in plan.tool_face_targets_deg)
        + f"°, rotate the rest at {plan.rotate_rop_ft_per_h:g} ft/h); true open-hole friction "
        + " → ".join(f"{mu:g}" for _, _, mu in true_zones(case, plan))
        + " along the hole, unknown to the controllers; MWD every "
        f"{case.value('mwd', 'update_period_s'):g} s. Tunings: auto (estimator, and at every "
        "stand a slide test on the updated model scaling the τ map), once (the same at the "
        "first stand), analytical (Eq. 57), operator.",
        "The auto-tuned controller follows the plant as friction and depth grow; a tuning left "
        "from the top of the lateral, the analytical τ and the operators' τ do not.",
        obs, checks, [png],
        [("Stands (all variants)", rows, ROW_COLUMNS), ("τ identified", identified, id_cols)],
        [path, id_path])
