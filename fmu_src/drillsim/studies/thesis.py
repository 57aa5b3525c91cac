"""The thesis's studies (docs/model.md) reproduced: each writes CSV and PNG files into a folder
and returns a :class:`Report` (what was run, what was expected, what came out, checks).

``drillsim study NAME --out DIR`` runs one; ``python -m drillsim.studies --all --out docs/``
runs all of them and writes ``docs/validation.md`` (figures and tables under
``docs/validation/``). Studies: ``static``, ``strings``, ``wells``,
``operating_parameters``, ``excess_friction``, ``appalachia``, ``groundbirch``,
``sensitivity``. The numbers in the report are computed, never typed in: the expectations
are the thesis's or plain physics, and a check that fails is reported as failed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drillsim.case import load_case
from drillsim.studies.report import Context, Report, _bar_plot, _columns, _f, _num, _step_rows
from drillsim.studies.slide_study import field_time_constant_s
from drillsim.timeseries import RUN_COLUMNS, atomic_write, plot_run, write_csv
from drillsim.units import FT, LBF

APPALACHIA_MD = (5000.0, 8250.0, 250.0)
#: Groundbirch sections (surveys/README.md), MD in metres: start of each section, and the heel
GROUNDBIRCH_SECTIONS_M = (("KOP #1", 1417.0), ("tangent", 1631.0), ("KOP #2", 1791.0),
                          ("heel", 2353.0))
SENSITIVITY_MD_FT = 7000.0





def study_static(folder: Path, ctx: Context) -> Report:
    """Table 4.1 string hanging in a vertical hole: stretch vs Σ P·L/(A·E)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drillsim.physics.simulator import Simulation
    from drillsim.units import PPG, PSI

    case = load_case("static_1000ft")
    sim = Simulation(case)
    m = sim.model
    e_mod = case.value("string", "youngs_modulus_psi") * PSI
    rho = case.value("string", "steel_density_lb_per_ft3") * 16.01846337
    bf = 1.0 - case.value("fluid", "mud_weight_ppg") * PPG / rho
    rows = []
    below = 0.0
    stretch_total = 0.0
    comps = [c for c in m.mesh.components if c.length_m > 0]
    analytic_u = np.zeros(m.n_nodes)
    sec_stretch = []
    for comp in reversed(comps):
        w = rho * 9.80665 * comp.area_m2 * bf
        p_mean = below + 0.5 * w * comp.length_m
        s = p_mean * comp.length_m / (comp.area_m2 * e_mod)
        sec_stretch.append((comp, below, w, p_mean, s))
        below += w * comp.length_m
    for comp, p_below, _w, p_mean, s in reversed(sec_stretch):
        stretch_total += s
        rows.append({"component": comp.kind, "length_ft": comp.length_m / FT,
                     "od_in": comp.od_m / 0.0254, "id_in": comp.id_m / 0.0254,
                     "tension_bottom_lbf": p_below / LBF, "mean_tension_lbf": p_mean / LBF,
                     "stretch_PL_AE_in": s / 0.0254})
    # analytic displacement along the string: u(s) = ∫0^s T/(EA)
    s_nodes = m.mesh.node_s_m
    tension = np.zeros(m.n_nodes)
    for i in range(m.n_nodes):
        tension[i] = sum(w * max(0.0, min(c.length_m, top + c.length_m - s_nodes[i]))
                         for c, top, w in _tops(comps, rho, bf))
    analytic_u[1:] = np.cumsum(0.5 * (tension[1:] + tension[:-1]) * m.mesh.elem_length_m
                               / (m.mesh.elem_area_m2 * e_mod))
    fe = sim.ua - sim.ua[0]
    err = abs(fe[-1] - stretch_total) / stretch_total
    rows.append({"component": "total", "length_ft": sum(c.length_m for c in comps) / FT,
                 "stretch_PL_AE_in": stretch_total / 0.0254,
                 "stretch_simulated_in": fe[-1] / 0.0254})
    cols = ["component", "length_ft", "od_in", "id_in", "tension_bottom_lbf",
            "mean_tension_lbf", "stretch_PL_AE_in", "stretch_simulated_in"]
    csv_path = folder / "static_stretch.csv"
    write_csv(csv_path, rows, cols)
    prof_path = folder / "static_profile.csv"
    write_csv(prof_path, [{"depth_ft": s / FT, "u_simulated_in": a / 0.0254,
                           "u_analytic_in": b / 0.0254}
                          for s, a, b in zip(s_nodes, fe, analytic_u, strict=True)])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(fe / 0.0254, s_nodes / FT, "o", ms=3, label="simulated (static equilibrium)")
    ax.plot(analytic_u / 0.0254, s_nodes / FT, "-", label="∫ T/(EA) ds (analytic)")
    ax.invert_yaxis()
    ax.set_xlabel("axial displacement [in]")
    ax.set_ylabel("depth below the top drive [ft]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Static check: Table 4.1 string hanging in a vertical hole", fontsize=10)
    fig.tight_layout()
    png = folder / "static_profile.png"
    atomic_write(png, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return Report(
        "static", "Static check (thesis §4.1, Table 4.1)",
        "`static_1000ft`: the Table 4.1 string hanging from the block in the vertical well, "
        "buoyed in 10 ppg mud; static equilibrium of the FE model (no dynamics).",
        "Stretch of the bit = Σ P·L/(A·E) over the sections, P the mean (buoyed) tension of "
        "each section; linear elements with nodal loads are exact at the nodes for this case.",
        [f"Simulated stretch {fe[-1] / 0.0254:.4f} in, Σ P·L/(A·E) "
         f"{stretch_total / 0.0254:.4f} in (relative difference {100 * err:.2e} %)."],
        [("stretch within 0.1 % of Σ P·L/(A·E)", err < 1e-3)], [png],
        [("Sections", rows, cols)], [csv_path, prof_path])


def _tops(comps, rho, bf):
    top = 0.0
    out = []
    for c in comps:
        out.append((c, top, rho * 9.80665 * c.area_m2 * bf))
        top += c.length_m
    return out


def study_strings(folder: Path, ctx: Context) -> Report:
    cases = [(f"string #{i}", load_case(f"string{i}_step"), {}) for i in (1, 2, 3)]
    rows = _step_rows(ctx, cases, start_s=10.0)
    cols = _columns(rows, ["case", "method"])
    path = folder / "strings_step.csv"
    write_csv(path, rows, cols)
    pos = [r for r in rows if r["method"] == "position"]
    png = folder / "strings_step.png"
    _bar_plot(pos, "case", png, "Strings #1–#3, vertical well, off bottom: position test")
    figs = [png] + _example_plots(folder, [("string1_step", "position", {"start_s": 10.0}),
                                           ("string3_step", "position", {"start_s": 10.0})])
    t1, t2, t3 = (_num(r["time_constant_s"]) for r in pos)
    d1, d2, d3 = (_num(r["dead_time_s"]) for r in pos)
    return Report(
        "strings", "Drill-string composition (thesis §4.3, strings #1–#3)",
        "`string1_step`, `string2_step`, `string3_step`: vertical well, off bottom, 10 s "
        "relaxation, then the top drive 0 → 60 rpm (speed test) and a 0 → 60 → 0 rpm move "
        "(position test).",
        "In a vertical hole the soft string has no side force, so no friction: the response is "
        "the torsional wave (√(G/ρ) is the same for every steel section) and the inertia of the "
        "BHA on the drill-pipe spring. Heavier BHAs (1,500 ft of 7 in collars in #2 and #3) "
        "should respond more slowly than the uniform string #1; the analytical τ is ≈ 0 (no "
        "string delta torque without friction).",
        [f"Position test: T_d {_f(d1)} / {_f(d2)} / {_f(d3)} s, τ {_f(t1)} / {_f(t2)} / "
         f"{_f(t3)} s for strings #1 / #2 / #3."],
        [("strings with collars (#2, #3) have a larger τ than string #1", min(t2, t3) > t1)],
        figs, [("Strings #1–#3", rows, cols)], [path])


def _example_plots(folder: Path, items: Sequence[tuple[str, str, dict[str, Any]]]
                   ) -> list[Path]:
    from drillsim.analysis.step_test import plot_step_test, step_test

    out = []
    for name, method, opts in items:
        res = step_test(load_case(name), method, **opts)
        png = folder / f"{name}_{method}_step.png"
        plot_step_test(res, png, title=name)
        out.append(png)
    return out


def study_wells(folder: Path, ctx: Context) -> Report:
    names = ("vertical", "build", "slant", "lateral")
    cases = [(n, load_case(f"well_{n}"), {}) for n in names]
    rows = _step_rows(ctx, cases, start_s=10.0)
    cols = _columns(rows, ["case", "method"])
    path = folder / "wells_step.csv"
    write_csv(path, rows, cols)
    pos = {r["case"]: r for r in rows if r["method"] == "position"}
    spd = {r["case"]: r for r in rows if r["method"] == "speed"}
    png = folder / "wells_step.png"
    _bar_plot(list(pos.values()), "case", png, "String #1 in four wells, off bottom: position test")
    figs = [png] + _example_plots(folder, [("well_lateral", "position", {"start_s": 10.0}),
                                           ("well_lateral", "speed", {"start_s": 10.0})])

    def largest(d: dict[str, dict[str, Any]], col: str) -> bool:
        return all(_num(d["lateral"][col]) >= _num(d[n][col]) for n in names)

    obs = [f"{m} test — " + ", ".join(
        f"{n}: T_d {_f(d[n]['dead_time_s'])} s, τ {_f(d[n]['time_constant_s'])} s, analytical "
        f"τ {_f(d[n]['analytical_time_constant_s'])} s" for n in names)
        for m, d in (("position", pos), ("speed", spd))]
    return Report(
        "wells", "Well trajectory (thesis §4.4)",
        "`well_vertical`, `well_build`, `well_slant`, `well_lateral`: string #1 (5,000 ft) off "
        "bottom, 10 s relaxation, speed test and position test at 60 rpm.",
        "Thesis: T_d and τ largest in the lateral (the most side force, hence friction).", obs,
        [("position test: T_d largest in the lateral", largest(pos, "dead_time_s")),
         ("position test: τ largest in the lateral", largest(pos, "time_constant_s")),
         ("speed test: T_d largest in the lateral", largest(spd, "dead_time_s")),
         ("speed test: τ largest in the lateral", largest(spd, "time_constant_s")),
         ("analytical τ largest in the lateral", largest(pos, "analytical_time_constant_s"))],
        figs, [("Wells", rows, cols)], [path])


def study_operating_parameters(folder: Path, ctx: Context) -> Report:
    from drillsim.control.runner import run_case

    case = load_case("operating_parameters")
    res = run_case(case)
    path = folder / "operating_parameters.csv"
    write_csv(path, res.rows, RUN_COLUMNS)
    png = folder / "operating_parameters.png"
    plot_run(res.rows, png, title="Operating parameters (thesis Table 4.5), string #1")
    t = np.array([r["time_s"] for r in res.rows])
    wob = np.array([r["wob_lbf"] for r in res.rows])
    bit = np.array([r["bit_rpm"] for r in res.rows])
    rop = np.array([r["rop_ft_per_h"] for r in res.rows])
    tag = float(t[np.argmax(wob > 0)]) if np.any(wob > 0) else math.nan
    windows = [(5, 10), (10, 25), (25, 40), (40, 45), (45, 50), (50, 55), (55, 60)]
    table = []
    for a, b in windows:
        sel = (t >= a + 0.6 * (b - a)) & (t <= b)
        table.append({"window_s": f"{a}–{b}", "bit_rpm": float(np.mean(bit[sel])),
                      "wob_lbf": float(np.mean(wob[sel])), "rop_ft_per_h": float(np.mean(rop[sel])),
                      "surface_torque_ftlbf": float(np.mean(
                          [r["surface_torque_ftlbf"] for r, s in zip(res.rows, sel, strict=True)
                           if s]))})
    cols = ["window_s", "bit_rpm", "wob_lbf", "rop_ft_per_h", "surface_torque_ftlbf"]
    write_csv(folder / "operating_parameters_windows.csv", table, cols)
    return Report(
        "operating_parameters", "Operating parameters, 60 s (thesis Table 4.5)",
        "`operating_parameters`: string #1, vertical well, bit 0.5 ft off bottom; set points "
        "(ROP ft/h, rpm) 0 s (0, 0); 5 s (0, 50); 10 s (120, 50); 40 s (120, 60); 45 s (60, 60); "
        "50 s (60, 30); 55 s (120, 60); closed loop with the tuned hoist and top-drive PIs.",
        "The bit tags bottom at ≈ 25 s (thesis); WOB builds while the block keeps coming down "
        "faster than the bit drills; bit RPM follows the top drive.",
        [f"Bit tags bottom (first WOB > 0) at {tag:.2f} s.",
         "Means over the last 40 % of each set-point window are in the table."],
        [("bit tags bottom between 20 and 30 s", 20.0 <= tag <= 30.0)], [png],
        [("Set-point windows", table, cols)], [path, folder / "operating_parameters_windows.csv"])


def study_excess_friction(folder: Path, ctx: Context) -> Report:
    from drillsim.analysis.step_test import plot_step_test, step_test
    from drillsim.control.runner import run_case

    slide = run_case(load_case("excess_friction_slide"))
    p1 = folder / "excess_friction_slide.csv"
    write_csv(p1, slide.rows, RUN_COLUMNS)
    png1 = folder / "excess_friction_slide.png"
    plot_run(slide.rows, png1, title="Excess friction (μ 0.5, slant): slide, rotate from 20 s")
    t = np.array([r["time_s"] for r in slide.rows])
    hook = np.array([r["hook_load_lbf"] for r in slide.rows])
    depth = np.array([r["bit_depth_ft"] for r in slide.rows])
    vel = np.gradient(depth, t) * 3600.0
    table = []
    for label, a, b in (("sliding, 120 ft/h, no rotation", 8.0, 20.0),
                        ("rotating at 60 rpm", 28.0, 40.0)):
        sel = (t >= a) & (t < b)
        table.append({"phase": label, "window_s": f"{a:g}–{b:g}",
                      "hook_load_std_lbf": float(np.std(hook[sel])),
                      "bit_velocity_mean_ft_per_h": float(np.mean(vel[sel])),
                      "bit_velocity_std_ft_per_h": float(np.std(vel[sel]))})
    cols = ["phase", "window_s", "hook_load_std_lbf", "bit_velocity_mean_ft_per_h",
            "bit_velocity_std_ft_per_h"]
    write_csv(folder / "excess_friction_slide_windows.csv", table, cols)
    bias_case = load_case("excess_friction_bias")
    bias = run_case(bias_case)
    p2 = folder / "excess_friction_bias.csv"
    write_csv(p2, bias.rows, RUN_COLUMNS)
    png2 = folder / "excess_friction_bias.png"
    plot_run(bias.rows, png2, title="Excess friction, right-hand bias: 0 → 60 → 0 rpm for 1 s")
    res = step_test(bias_case, "position", move_deg=360.0, start_s=5.0)
    png3 = folder / "excess_friction_bias_step.png"
    plot_step_test(res, png3, title="excess_friction_bias")
    s = res.summary()
    h_slide, h_rot = table[0]["hook_load_std_lbf"], table[1]["hook_load_std_lbf"]
    return Report(
        "excess_friction", "Excess friction on the slant well (thesis §4.6)",
        "`excess_friction_slide`: slant well, μ = 0.5, string #1, slide at 120 ft/h without "
        "rotation, then 60 rpm from 20 s. `excess_friction_bias`: a 0 → 60 → 0 rpm one-second "
        "move (one turn of the top drive).",
        "Axial chatter (stick-slip of the sliding string) while sliding without rotation, gone "
        "once the top drive turns (rotation turns friction into torque and frees the axial "
        "motion). The one-turn move gives the tool face a right-hand bias smaller than the "
        "move, late.",
        [f"Hook-load std {h_slide:,.0f} lbf sliding vs {h_rot:,.0f} lbf rotating; bit velocity "
         f"{table[0]['bit_velocity_mean_ft_per_h']:.0f} ± "
         f"{table[0]['bit_velocity_std_ft_per_h']:.0f} ft/h sliding vs "
         f"{table[1]['bit_velocity_mean_ft_per_h']:.0f} ± "
         f"{table[1]['bit_velocity_std_ft_per_h']:.0f} ft/h rotating.",
         f"One-turn move: top drive {s['top_drive_move_deg']:.0f}°, housing (tool face) "
         f"{s['housing_move_deg']:.0f}°; T_d {_f(s['dead_time_s'])} s, τ "
         f"{_f(s['time_constant_s'])} s."],
        [("hook load fluctuates more while sliding than while rotating", h_slide > h_rot),
         ("the one-turn move reaches the tool face less than the full turn",
          0.0 < _num(s["housing_move_deg"]) < _num(s["top_drive_move_deg"]))],
        [png1, png2, png3], [("Slide vs rotate", table, cols)],
        [p1, p2, folder / "excess_friction_slide_windows.csv"])


def study_appalachia(folder: Path, ctx: Context) -> Report:
    from drillsim.analysis.sweep import make_spec, plot_sweep, run_sweep

    start, stop, step = APPALACHIA_MD
    tables = []
    figs = []
    csvs = []
    by_method = {}
    for method in ("position", "speed"):
        spec = make_spec("appalachia", f"{start:g}:{stop:g}:{step:g}", method=method)
        out = folder / f"appalachia_{method}.csv"
        rows = run_sweep(spec, workers=ctx.workers, scheduler=ctx.scheduler,
                         executor=ctx.executor(), output=out, resume=False,
                         progress=ctx.progress)
        png = folder / f"appalachia_{method}.png"
        plot_sweep(rows, png, title=f"Appalachia, {method} test, bit 50 ft off bottom",
                   reference=[(x, field_time_constant_s(x)) for x in (5000.0, 8000.0)],
                   reference_label="field τ (Marcellus operators)")
        figs.append(png)
        csvs.append(out)
        cols = ["md_ft", "dead_time_s", "time_constant_s", "analytical_time_constant_s",
                "fit_dead_time_s", "fit_time_constant_s", "fit_nrmse", "move_deg",
                "housing_move_deg", "string_delta_torque_ftlbf", "wall_s"]
        tables.append((f"Appalachia, {method} test", rows, cols))
        by_method[method] = rows
    figs += _example_plots(folder, [("appalachia", "position", {}),
                                    ("appalachia", "speed", {})])
    pos = by_method["position"]
    md = np.array([_num(r["md_ft"]) for r in pos])
    tau = np.array([_num(r["time_constant_s"]) for r in pos])
    td = np.array([_num(r["dead_time_s"]) for r in pos])
    tau_a = np.array([_num(r["analytical_time_constant_s"]) for r in pos])
    ok = np.isfinite(tau)
    slope_tau = float(np.polyfit(md[ok], tau[ok], 1)[0]) * 1000 if ok.sum() > 1 else math.nan
    slope_td = float(np.polyfit(md[ok], td[ok], 1)[0]) * 1000 if ok.sum() > 1 else math.nan
    i5 = int(np.argmin(abs(md - 5000)))
    i8 = int(np.argmin(abs(md - 8000)))
    under = int(np.sum(tau_a[ok] < tau[ok]))
    wall = sum(_num(r.get("wall_s")) for r in pos + by_method["speed"])
    obs = [f"Position test: τ {_f(tau[i5])} s at 5,000 ft and {_f(tau[i8])} s at 8,000 ft "
           f"(field ≈ 8 and ≈ 20 s); T_d {_f(td[i5])} → {_f(td[i8])} s; analytical τ "
           f"{_f(tau_a[i5])} → {_f(tau_a[i8])} s.",
           f"Linear trend: τ {slope_tau:+.2f} s and T_d {slope_td:+.2f} s per 1,000 ft; "
           f"the analytical τ is below the simulated τ at {under} of {int(ok.sum())} depths.",
           f"Simulation time of the {len(pos)} + {len(pos)} step tests: {wall:.1f} s "
           "(sum over workers)."]
    fit_td = np.array([_num(r["fit_dead_time_s"]) for r in pos])
    fit_tau = np.array([_num(r["fit_time_constant_s"]) for r in pos])
    moves = sorted({_num(r["move_deg"]) for r in pos})
    obs.append(f"FOPDT fit of the position responses: T_d {_f(np.nanmin(fit_td))}–"
               f"{_f(np.nanmax(fit_td))} s with τ {_f(np.nanmin(fit_tau), 3)}–"
               f"{_f(np.nanmax(fit_tau), 3)} s: the housing follows the top-drive angle as a "
               "delayed, scaled copy (a pure delay), not through a first-order lag. The "
               "analytical τ is within "
               f"{_f(100 * np.nanmax(abs(tau_a[md >= 6000] - td[md >= 6000]) / td[md >= 6000]), 0)}"
               " % of the simulated T_d from 6,000 ft down.")
    obs.append("Automatic move sizes (steady twist + one turn, whole turns): "
               + ", ".join(f"{m:.0f}°" for m in moves) + "; the position τ steps up where the "
               "move grows by a turn (the housing cannot finish before the top drive does).")
    spd = by_method["speed"]
    tau_s = np.array([_num(r["time_constant_s"]) for r in spd])
    obs.append(f"Speed test: T_d {_f(spd[i5]['dead_time_s'])} → {_f(spd[i8]['dead_time_s'])} s, "
               f"τ {_f(tau_s[i5])} → {_f(tau_s[i8])} s.")
    return Report(
        "appalachia", "Appalachia case study (thesis §5.1)",
        "`appalachia`: Marcellus well, generic string with the drill pipe stretched to each bit "
        "depth 5,000–8,250 ft every 250 ft, bit 50 ft off bottom, casing shoe 5,000 ft, μ 0.1 "
        "cased / 0.3 open hole, 60 rpm, no flow; position and speed tests, with the analytical "
        "τ of thesis Eq. 57 from the simulated string delta torque.",
        "τ grows with MD in the lateral, ≈ 8 s at 5,000 ft to ≈ 20 s at 8,000 ft as tuned by "
        "Marcellus operators (docs/tool_face_control.md); T_d grows with MD; the analytical τ "
        "underestimates "
        "(thesis).",
        obs,
        [("τ grows with MD (position test, positive trend)", slope_tau > 0),
         ("T_d grows with MD (position test, positive trend)", slope_td > 0),
         ("τ at 8,000 ft within 50 % of the field's 20 s", abs(tau[i8] - 20.0) <= 10.0),
         ("τ at 5,000 ft within 50 % of the field's 8 s", abs(tau[i5] - 8.0) <= 4.0),
         ("analytical τ below the simulated τ at most depths", under > ok.sum() / 2)],
        figs, tables, csvs)


def study_groundbirch(folder: Path, ctx: Context) -> Report:
    tasks = []
    for well in ("f4_15", "e4_15"):
        case = load_case(f"groundbirch_{well}")
        for section, md_m in GROUNDBIRCH_SECTIONS_M:
            md_ft = md_m / FT
            over = {"string.bit_depth_ft": round(md_ft, 2),
                    "well.hole_depth_ft": round(md_ft + 50.0, 2)}
            for method in ("position", "speed"):
                tasks.append((case, over, {"well": well.upper().replace("_", "-"),
                                           "section": section, "md_m": md_m,
                                           "md_ft": md_ft, "method": method},
                              {"method": method}))
    rows = ctx.step_tests(tasks)
    cols = _columns(rows, ["well", "section", "md_m", "md_ft", "method"])
    path = folder / "groundbirch.csv"
    write_csv(path, rows, cols)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, method in zip(axes, ("position", "speed"), strict=True):
        for well, mk in (("F4-15", "o"), ("E4-15", "s")):
            sel = [r for r in rows if r["well"] == well and r["method"] == method]
            x = [r["md_m"] for r in sel]
            ax.plot(x, [_num(r.get("time_constant_s")) for r in sel], mk + "-",
                    label=f"{well} τ")
            ax.plot(x, [_num(r.get("dead_time_s")) for r in sel], mk + ":", label=f"{well} T_d")
            ax.plot(x, [_num(r.get("analytical_time_constant_s")) for r in sel], mk + "--",
                    alpha=0.6, label=f"{well} analytical τ")
        for name, md_m in GROUNDBIRCH_SECTIONS_M:
            ax.axvline(md_m, color="grey", lw=0.5)
            ax.text(md_m, 0, name, fontsize=7, rotation=90,
                    va="bottom")
        ax.set_xlabel("bit MD [m]")
        ax.set_title(f"Groundbirch, {method} test", fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("time [s]")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    png = folder / "groundbirch.png"
    atomic_write(png, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    pos = [r for r in rows if r["method"] == "position"]
    obs = [f"{r['well']} {r['section']} ({r['md_m']:.0f} m): T_d {_f(r.get('dead_time_s'))} s, "
           f"τ {_f(r.get('time_constant_s'))} s, analytical τ "
           f"{_f(r.get('analytical_time_constant_s'))} s" for r in pos]
    heel_larger = all(
        _num(next(r for r in pos if r["well"] == w and r["section"] == "heel")["dead_time_s"])
        > _num(next(r for r in pos if r["well"] == w and r["section"] == "KOP #1")
               ["dead_time_s"]) for w in ("F4-15", "E4-15"))
    return Report(
        "groundbirch", "Groundbirch case study (thesis §5.2, Montney F4-15 and E4-15)",
        "`groundbirch_f4_15`, `groundbirch_e4_15`: slim-hole string (4 in DP and HWDP, 4.75 in "
        "motor), bit 50 ft off bottom at the start of KOP #1 (1,417 m), the tangent (1,631 m), "
        "KOP #2 (1,791 m) and the heel (2,353 m); μ 0.25 cased / 0.3; 60 rpm; position and "
        "speed tests.",
        "T_d and τ grow from KOP #1 to the heel as the string gets longer and the inclined "
        "part (side force, friction) grows; the two wells are similar (same string and depths, "
        "F4-15 has a surface nudge).",
        obs, [("position test: T_d at the heel larger than at KOP #1 in both wells",
               heel_larger)], [png], [("Groundbirch", rows, cols)], [path])


def study_sensitivity(folder: Path, ctx: Context) -> Report:
    base = load_case("appalachia")
    md = SENSITIVITY_MD_FT
    off = {"string.bit_depth_ft": md, "well.hole_depth_ft": md + 50.0}
    on = {"string.bit_depth_ft": md, "well.hole_depth_ft": md}
    tasks = []
    for mu in (0.1, 0.2, 0.3, 0.4, 0.5):
        tasks.append((base, {**off, "friction.open_hole": mu},
                      {"study": "friction", "parameter": "friction.open_hole", "value": mu},
                      {"method": "position"}))
    for comp in ("appalachia_generic", "string1_dp_motor", "string2_dp_dc_motor",
                 "string3_dp_hwdp_dc_motor", "groundbirch_slimhole"):
        tasks.append((base, {**off, "string.components": comp},
                      {"study": "string", "parameter": "string.components", "value": comp},
                      {"method": "position"}))
    for wob in (0.0, 5000.0, 10000.0, 20000.0, 30000.0):
        tasks.append((base, on, {"study": "wob", "parameter": "wob_lbf (400 gpm)",
                                 "value": wob},
                      {"method": "position", "wob_lbf": wob, "flow_gpm": 400.0}))
    for csf in (5000.0, 10000.0, 20000.0, 40000.0):
        tasks.append((base, {**on, "formation.compressive_strength_psi": csf},
                      {"study": "formation", "parameter":
                       "formation.compressive_strength_psi (WOB 20,000 lbf, 400 gpm)",
                       "value": csf},
                      {"method": "position", "wob_lbf": 20000.0, "flow_gpm": 400.0}))
    rows = ctx.step_tests(tasks)
    cols = _columns(rows, ["study", "parameter", "value"])
    path = folder / "sensitivity.csv"
    write_csv(path, rows, cols)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    for ax, study in zip(axes.ravel(), ("friction", "string", "wob", "formation"), strict=True):
        sel = [r for r in rows if r["study"] == study]
        labels = [str(r["value"]) for r in sel]
        x = np.arange(len(sel))
        for col, lab, mk in (("dead_time_s", "T_d", "o-"), ("time_constant_s", "τ", "s-"),
                             ("analytical_time_constant_s", "analytical τ", "^--")):
            ax.plot(x, [_num(r.get(col)) for r in sel], mk, label=lab)
        ax.set_xticks(x, labels, fontsize=7, rotation=15 if study == "string" else 0)
        ax.set_title(sel[0]["parameter"], fontsize=9)
        ax.grid(alpha=0.3)
        ax.set_ylabel("time [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Sensitivity of T_d and τ, Appalachia well, bit at {md:,.0f} ft "
                 "(position test, 60 rpm)", fontsize=10)
    fig.tight_layout()
    png = folder / "sensitivity.png"
    atomic_write(png, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)

    def series(study: str, col: str) -> list[float]:
        return [_num(r.get(col)) for r in rows if r["study"] == study]

    fr_tau = series("friction", "time_constant_s")
    fr_td = series("friction", "dead_time_s")
    obs = []
    for study in ("friction", "string", "wob", "formation"):
        sel = [r for r in rows if r["study"] == study]
        obs.append(f"{sel[0]['parameter']}: " + "; ".join(
            f"{r['value']}: T_d {_f(r.get('dead_time_s'))}, τ {_f(r.get('time_constant_s'))}, "
            f"τ_a {_f(r.get('analytical_time_constant_s'))} s"
            + (f" (WOB {_f(r.get('wob_lbf'), 0)} lbf)" if study in ("wob", "formation") else "")
            + (" — housing never still: stick-slip, not a first-order response"
               if "not still" in str(r.get("notes", "")) else "")
            + (f" [{r['error']}]" if r.get("error") else "") for r in sel))
    return Report(
        "sensitivity", "Sensitivity of τ and T_d (friction, string, WOB, formation)",
        f"Appalachia well, bit at {md:,.0f} ft, position test at 60 rpm. Friction: open-hole μ "
        "0.1–0.5, off bottom. String: five compositions (drill pipe fitted to the depth), off "
        "bottom. WOB: on bottom, the hook slacked off by 0–30 klbf, 400 gpm through the motor. "
        "Formation: compressive strength 5–40 kpsi at 20 klbf and 400 gpm.",
        "More friction → more string delta torque, more trapped twist → larger T_d and τ "
        "(and larger analytical τ). Heavier BHAs add inertia. WOB adds reactive motor torque "
        "and side force from compression; formation strength changes how fast the bit "
        "drills off the slacked-off weight.",
        obs,
        [("T_d grows with open-hole friction", bool(np.all(np.diff(fr_td) > 0))),
         ("τ grows with open-hole friction", bool(np.all(np.diff(fr_tau) > 0))),
         ("T_d + τ (time to the 63.2 % point) grows with open-hole friction",
          bool(np.all(np.diff(np.add(fr_td, fr_tau)) > 0))),
         ("analytical τ grows with open-hole friction",
          bool(np.all(np.diff(series("friction", "analytical_time_constant_s")) > 0)))],
        [png], [("Sensitivity", rows, cols)], [path])


def _slide_row(case_name: str, overrides: dict[str, Any], labels: dict[str, Any]
               ) -> dict[str, Any]:
    """One sliding step test (worker function: module level so processes can run it)."""
    from drillsim.analysis.slide_test import slide_step_test

    started = time.perf_counter()
    try:
        result = slide_step_test(load_case(case_name).with_overrides(overrides), dt=0.005,
                                 observe_s=900.0)
        row = {**labels, **result.summary()}
    except Exception as exc:  # report the failing case and keep the others
        row = {**labels, "error": f"{type(exc).__name__}: {exc}"}
    row["wall_s"] = time.perf_counter() - started
    return row


def study_slide(folder: Path, ctx: Context) -> Report:
    tasks = [("appalachia", {"string.bit_depth_ft": md}, {"series": "appalachia MD",
                                                            "md_ft": md, "mu_open": 0.3})
             for md in (5000.0, 6000.0, 7000.0, 8000.0)]
    tasks += [("well_lateral", {"friction.open_hole": mu}, {"series": "lateral friction",
                                                             "md_ft": 5000.0, "mu_open": mu})
              for mu in (0.2, 0.3, 0.4)]
    ex = ctx.executor()
    if ex is None:
        rows = [_slide_row(*t) for t in tasks]
    else:
        rows = [f.result() for f in [ex.submit(_slide_row, *t) for t in tasks]]
    cols = ["series", "md_ft", "mu_open", "dead_time_s", "time_constant_s",
            "analytical_time_constant_s", "tool_face_change_deg", "wob_lbf", "rop_ft_per_h",
            "wall_s"]
    path = folder / "slide_step_tests.csv"
    write_csv(path, rows, cols)
    app = [r for r in rows if r["series"] == "appalachia MD"]
    fri = [r for r in rows if r["series"] == "lateral friction"]
    tau_md = [_num(r.get("time_constant_s")) for r in app]
    td_md = [_num(r.get("dead_time_s")) for r in app]
    tau_mu = [_num(r.get("time_constant_s")) for r in fri]
    td_mu = [_num(r.get("dead_time_s")) for r in fri]
    png = folder / "slide_step_tests.png"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    md = [r["md_ft"] for r in app]
    ax1.plot(md, tau_md, "o-", label="τ sliding")
    ax1.plot(md, td_md, "s-", label="T_d sliding")
    ax1.plot(md, [_num(r.get("analytical_time_constant_s")) for r in app], "^--",
             label="viscous c/k")
    ax1.plot([5000, 8000], [field_time_constant_s(5000), field_time_constant_s(8000)], "k:",
             label="field τ")
    ax1.set_xlabel("bit depth [ft]")
    ax1.set_ylabel("time [s]")
    ax1.set_title("Appalachia, sliding at 60 ft/h")
    ax1.legend(fontsize=8)
    ax2.plot([r["mu_open"] for r in fri], tau_mu, "o-", label="τ sliding")
    ax2.plot([r["mu_open"] for r in fri], td_mu, "s-", label="T_d sliding")
    ax2.set_xlabel("open-hole friction factor [-]")
    ax2.set_ylabel("time [s]")
    ax2.set_title("5,000 ft lateral, sliding at 60 ft/h")
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    obs = [f"Appalachia sliding: τ {', '.join(_f(x, 1) for x in tau_md)} s and T_d "
           f"{', '.join(_f(x, 1) for x in td_md)} s at 5,000 / 6,000 / 7,000 / 8,000 ft "
           "(field τ ≈ 8 → 20 s).",
           f"Lateral, open-hole μ 0.2 / 0.3 / 0.4: τ {', '.join(_f(x, 1) for x in tau_mu)} s, "
           f"T_d {', '.join(_f(x, 1) for x in td_mu)} s.",
           "Off bottom (the thesis's tests, studies above) the housing follows a move within "
           "seconds and friction goes into the dead time; sliding, the same strings answer "
           "a 90° move with T_d and τ of tens of seconds that grow with MD and friction: the "
           "axial motion turns torsional Coulomb friction into a viscous torque μF_N r²/u̇ per "
           "contact. The viscous estimate c/k overestimates the simulated τ (a distributed "
           "damped string relaxes faster than one lump), but ranks the cases the same way."]
    return Report(
        "slide", "Dead time and time constant while sliding (what a slide controller faces)",
        "`drillsim step-test CASE --method slide`: the string slides on bottom at 60 ft/h "
        "with the motor at 400 gpm (draw-works PI tuned to the bit's dWOB/dROP), then the top "
        "drive turns 90° at 5 rpm; T_d, τ and K of the tool face (the same slide without the "
        "move subtracted, so the reactive-torque walk is not counted against the move; "
        "thresholds of `docs/analysis.md`); beside it the viscous estimate c/k, c = Σ μF_N r²/u̇.",
        "T_d and τ grow with MD and with friction (docs/tool_face_control.md: τ grows with MD in "
        "laterals, "
        "≈ 8 s at 5,000 ft to ≈ 20 s at 8,000 ft as tuned by Marcellus operators).",
        obs,
        [("τ grows with MD while sliding", bool(np.all(np.diff(tau_md) > 0))),
         ("T_d grows with MD while sliding", bool(np.all(np.diff(td_md) > 0))),
         ("τ grows with open-hole friction while sliding", bool(np.all(np.diff(tau_mu) > 0))),
         ("τ at 5,000 ft within 50 % of the field's 8 s", abs(tau_md[0] - 8.0) <= 4.0),
         ("τ at 8,000 ft within 50 % of the field's 20 s", abs(tau_md[-1] - 20.0) <= 10.0)],
        [png], [("Sliding step tests", rows, cols)], [path])


