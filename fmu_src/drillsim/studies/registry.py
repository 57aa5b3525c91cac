"""The registry of studies (``drillsim study NAME``, ``python -m drillsim.studies``) and the
run that writes ``docs/validation.md``."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from drillsim.errors import DrillsimError, SimulationError
from drillsim.studies.autotune import study_autotune
from drillsim.studies.lumped import study_lumped
from drillsim.studies.report import Context, Report, render_markdown, update_markdown
from drillsim.studies.rocking_study import study_rocking
from drillsim.studies.slide_study import study_slide_control
from drillsim.studies.table52 import study_table52
from drillsim.studies.tau_map import study_tau_map
from drillsim.studies.thesis import (
    study_appalachia,
    study_excess_friction,
    study_groundbirch,
    study_operating_parameters,
    study_sensitivity,
    study_slide,
    study_static,
    study_strings,
    study_wells,
)

STUDIES: dict[str, Callable[[Path, Context], Report]] = {
    "static": study_static,
    "strings": study_strings,
    "wells": study_wells,
    "operating_parameters": study_operating_parameters,
    "excess_friction": study_excess_friction,
    "appalachia": study_appalachia,
    "groundbirch": study_groundbirch,
    "sensitivity": study_sensitivity,
    "slide": study_slide,
    "lumped": study_lumped,
    "rocking": study_rocking,
    "slide_control": study_slide_control,
    "table52": study_table52,
    "tau_map": study_tau_map,
    "autotune": study_autotune,
}



def run_studies(names: Sequence[str], out: Path, *, workers: int | None = None,
                scheduler: str | None = None, progress: bool = False,
                markdown: bool = False) -> list[Report]:
    """Run studies into ``out/NAME/`` (or ``out/validation/NAME/`` + ``out/validation.md``;
    with a subset of the studies, their sections of an existing validation.md are replaced)."""
    unknown = [n for n in names if n not in STUDIES]
    if unknown:
        raise DrillsimError(f"unknown study {unknown[0]!r}; known: {', '.join(STUDIES)}",
                            where="study")
    everything = list(names) == list(STUDIES)
    markdown = markdown or everything
    root = Path(out) / "validation" if markdown else Path(out)
    ctx = Context(workers=workers, scheduler=scheduler, progress=progress)
    reports = []
    try:
        for name in names:
            folder = root / name
            folder.mkdir(parents=True, exist_ok=True)
            began = time.perf_counter()
            report = STUDIES[name](folder, ctx)
            report.wall_s = time.perf_counter() - began
            reports.append(report)
            ok = sum(c for _, c in report.checks)
            print(f"{name}: {ok}/{len(report.checks)} checks passed in {report.wall_s:.1f} s; "
                  f"wrote {folder}")
            for text, passed in report.checks:
                if not passed:
                    print(f"  ✗ {text}")
    finally:
        ctx.close()
    if markdown:
        md = Path(out) / "validation.md"
        if everything or not md.exists():
            render_markdown(reports, md)
        else:  # a subset: its sections replaced, the other studies' kept
            update_markdown(reports, md)
        print(f"wrote {md}")
    return reports


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m drillsim.studies", description=__doc__)
    ap.add_argument("names", nargs="*", help=f"studies ({', '.join(STUDIES)})")
    ap.add_argument("--all", action="store_true", help="every study, and validation.md")
    ap.add_argument("--out", default="docs", help="output folder (default docs)")
    ap.add_argument("--workers", type=int, help="local worker processes")
    ap.add_argument("--scheduler", help="Dask scheduler address")
    ap.add_argument("--markdown", action="store_true", help="write validation.md")
    args = ap.parse_args(argv)
    names = list(STUDIES) if args.all or not args.names else args.names
    try:
        run_studies(names, Path(args.out), workers=args.workers, scheduler=args.scheduler,
                    progress=sys.stderr.isatty(), markdown=args.markdown or args.all)
    except (DrillsimError, SimulationError) as exc:
        print(f"drillsim: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
