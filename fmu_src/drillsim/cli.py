"""Command line: drillsim survey, run, examples, build-fmu, cosim, step-test, sweep, study.

Units: inputs and outputs that people read are oilfield units, named in every column
(ft, in, lbf, ft·lbf, psi, ppg, gpm, rpm, ft/h, deg); the case files say so in their keys.
Every command prints a one-line error and exits with status 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from .errors import DrillsimError, SimulationError

EPILOG = ("Units: ft, in, lbf, ft·lbf, psi, ppg, gpm, rpm, ft/h, deg at the edges (named in every "
          "column and key); SI inside. Case-file keys: see README, section 'Case files'.")


def _cmd_survey(args: argparse.Namespace) -> int:
    from .survey import load_survey, survey_table, write_survey_csv

    rows = survey_table(load_survey(args.survey), step_ft=args.step_ft)
    if args.output:
        from .timeseries import atomic_write

        atomic_write(Path(args.output), lambda tmp: write_survey_csv(rows, tmp))
        print(f"wrote {len(rows)} rows to {args.output}")
    else:
        write_survey_csv(rows, sys.stdout)
    return 0


def _progress_bar(total_s: float, enabled: bool):
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=round(total_s, 3), unit="sim s", desc="simulating", leave=False,
               bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")

    def update(fraction: float) -> None:
        bar.n = round(fraction * total_s, 3)
        bar.refresh()

    return update, bar.close


def _cmd_run(args: argparse.Namespace) -> int:
    import time

    from .case import load_case
    from .runner import ClosedLoop
    from .timeseries import RUN_COLUMNS, plot_run, write_csv

    case = load_case(args.case)
    loop = ClosedLoop(case)
    end = args.end_time if args.end_time is not None else loop.end_time
    update, close = _progress_bar(end, not args.quiet and sys.stderr.isatty() or args.progress)
    start = time.perf_counter()
    try:
        result = loop.run(end, progress=update)
    finally:
        close()
    wall = time.perf_counter() - start
    out = Path(args.output) if args.output else Path(Path(case.source).stem + ".csv")
    write_csv(out, result.rows, RUN_COLUMNS)
    msg = (f"{case.source}: {end:g} s simulated in {wall:.2f} s ({end / wall:.0f}x real time), "
           f"{loop.sim.n} nodes; wrote {out}")
    if args.plot:
        plot_run(result.rows, Path(args.plot), title=Path(case.source).stem)
        msg += f" and {args.plot}"
    print(msg)
    return 0


def _cmd_examples(args: argparse.Namespace) -> int:
    import tomllib

    from .resources import bundled

    print("Bundled cases (drillsim run NAME):")
    for path in bundled("case"):
        meta = tomllib.loads(path.read_text(encoding="utf-8")).get("meta", {})
        print(f"  {path.stem:<24} {meta.get('description', '')}")
    print("Bundled surveys (well.survey = NAME):")
    for path in bundled("survey"):
        print(f"  {path.stem}")
    print("Bundled strings (string.components = NAME):")
    for path in bundled("string"):
        print(f"  {path.stem}")
    return 0


def _cmd_build_fmu(args: argparse.Namespace) -> int:
    root = Path(__file__).resolve().parents[2]
    script = root / "build_fmu.py"
    if not script.is_file():
        raise DrillsimError("build_fmu.py not found next to the package: build the FMUs from a "
                            "checkout of the project (python build_fmu.py)", str(script))
    sys.path.insert(0, str(root))
    import build_fmu  # type: ignore[import-not-found]

    out = Path(args.out)
    for path in build_fmu.build_all(out):
        print(f"built {path}")
    if not args.no_systems:
        from .ssp import standard_systems

        for path in standard_systems(out, out / "systems"):
            print(f"wrote {path}")
    return 0


def _pairs(items: Sequence[str] | None, option: str, what: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or ():
        key, eq, value = item.partition("=")
        if not eq or not key.strip() or not value.strip():
            raise DrillsimError(f"{option} {item!r}: expected {what}")
        out[key.strip()] = value.strip()
    return out


def _cmd_cosim(args: argparse.Namespace) -> int:
    import time

    from .cosim import connected_units, plot_results, run_system, write_results
    from .ssp import read_ssp

    system = read_ssp(args.system)
    replace = _pairs(args.replace, "--replace", "NAME=FILE.fmu")
    overrides = _pairs(args.set, "--set", "COMPONENT.VARIABLE=VALUE")
    start = system.start_time
    stop = args.stop_time if args.stop_time is not None else system.stop_time
    if stop is None:
        raise DrillsimError("the SSP has no default stop time: give --stop-time", args.system)
    step = args.step if args.step is not None else system.step or 0.01
    show = not args.quiet and sys.stderr.isatty() or args.progress
    update, close = _progress_bar(stop - start, show and (stop - start) / step >= 1000)
    began = time.perf_counter()
    try:
        result = run_system(args.system, stop_time=stop, step=step, replace=replace,
                            overrides=overrides, progress=update, method=args.method,
                            record=args.record or ())
    finally:
        close()
    wall = time.perf_counter() - began
    out = Path(args.output) if args.output else Path(Path(args.system).stem + ".csv")
    write_results(result, out)
    msg = (f"{args.system}: {stop - start:g} s simulated in {wall:.2f} s "
           f"({len(result['time']) - 1} steps of {step:g} s, {args.method}), "
           f"{len(result) - 1} variables; wrote {out}")
    if args.plot:
        plot_results(result, Path(args.plot), title=system.name,
                     units=connected_units(args.system))
        msg += f" and {args.plot}"
    print(msg)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="drillsim", description=__doc__.splitlines()[0],
                                 epilog=EPILOG)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("survey", help="minimum-curvature table of a survey",
                       description="Positions and DLS at every station and every --step-ft; "
                       "columns md_ft,inc_deg,azi_deg,north_ft,east_ft,tvd_ft,"
                       "dls_deg_per_100ft.", epilog=EPILOG)
    p.add_argument("survey", help="survey CSV (md_ft or md_m, inc_deg, azi_deg) or bundled name")
    p.add_argument("--step-ft", type=float, default=30.0, help="MD step [ft] (default 30)")
    p.add_argument("-o", "--output", help="CSV file (default: standard output)")
    p.set_defaults(func=_cmd_survey)

    p = sub.add_parser("run", help="closed-loop run of a case's schedule",
                       description="Simulate a case file (or bundled case name) with the "
                       "draw-works and top-drive PI controllers in the loop; writes the time "
                       "series (time_s, block_velocity_ft_per_h, hook_load_lbf, ...).",
                       epilog=EPILOG)
    p.add_argument("case", help="case TOML or bundled case name (see drillsim examples)")
    p.add_argument("-o", "--output", help="CSV file (default: CASE.csv here)")
    p.add_argument("--plot", help="also write a PNG of the main traces")
    p.add_argument("--end-time", type=float, help="simulated time [s] (default: case)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("examples", help="list the bundled cases, wells and strings")
    p.set_defaults(func=_cmd_examples)

    p = sub.add_parser("build-fmu", help="build the FMUs (as python build_fmu.py) and the "
                       "standard SSP systems (rotary_step, drill_ahead, slide_toolface, "
                       "slide_rocking)")
    p.add_argument("--out", default="build/fmu", help="output folder (default build/fmu)")
    p.add_argument("--no-systems", action="store_true",
                   help="only the FMUs, not the standard SSP systems in OUT/systems")
    p.set_defaults(func=_cmd_build_fmu)

    p = sub.add_parser("cosim", help="run an SSP system of FMUs (Gauss-Seidel master)",
                       description="Co-simulate an SSP file (e.g. rotary_step.ssp from "
                       "drillsim.ssp.standard_systems) with the project's master: fixed "
                       "communication step, Gauss-Seidel order (sources, plant, controllers) "
                       "so a plant -> controller -> plant loop adds no step of delay. Writes "
                       "a CSV with a time column and one column per connected variable, "
                       "named COMPONENT.VARIABLE, in the FMUs' SI units (N, N.m, m, m/s, rad, "
                       "rad/s, m3/s, Pa; tool face in deg).", epilog=EPILOG)
    p.add_argument("system", help="SSP file (zip with SystemStructure.ssd and the FMUs)")
    p.add_argument("--stop-time", type=float, help="end time [s] (default: the SSP's)")
    p.add_argument("--step", type=float,
                   help="communication step [s] (default: the SSP's, else 0.01)")
    p.add_argument("--replace", action="append", metavar="NAME=FILE.fmu",
                   help="run FILE.fmu (same port names) in place of component NAME; "
                   "repeatable")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE",
                   help="set a parameter (or hold an input) in SI units; repeatable")
    p.add_argument("--method", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="jacobi: every input from the previous step, as fmpy and libcosim "
                   "(one step of delay per connection)")
    p.add_argument("--record", action="append", metavar="COMP.VAR",
                   help="also record this unconnected output (e.g. DrillString.wob); "
                   "repeatable")
    p.add_argument("-o", "--output", help="CSV file (default: SYSTEM.csv here)")
    p.add_argument("--plot", help="also write a PNG of the connected variables")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    p.set_defaults(func=_cmd_cosim)

    from .cli_analysis import register

    register(sub)  # step-test, sweep, study
    from .cli_slide import register as register_slide

    register_slide(sub)  # slide-study, kpi
    from .cli_rigdata import register as register_rigdata

    register_rigdata(sub)  # import, calibrate
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    warnings.simplefilter("default")
    warnings.formatwarning = lambda msg, cat, *a, **k: f"drillsim: warning: {msg}\n"
    try:
        return int(args.func(args))
    except (DrillsimError, SimulationError) as exc:
        print(f"drillsim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drillsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
