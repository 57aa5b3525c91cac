"""A study's :class:`Report`, the :class:`Context` studies run their cases in, and the
helpers that format and render them into ``validation.md``."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drillsim.case import Case
from drillsim.timeseries import atomic_write

SUMMARY_COLS = ("dead_time_s", "time_constant_s", "analytical_time_constant_s",
                "fit_dead_time_s", "fit_time_constant_s", "fit_nrmse", "speed_dead_time_s",
                "speed_time_constant_s", "string_delta_torque_ftlbf", "steady_twist_deg",
                "move_deg", "housing_move_deg", "wob_lbf", "nodes", "wall_s", "notes", "error")


@dataclass
class Report:
    """One study's outcome, rendered into validation.md."""

    name: str
    title: str
    run: str
    expected: str
    observed: list[str] = field(default_factory=list)
    checks: list[tuple[str, bool]] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    tables: list[tuple[str, Sequence[dict[str, Any]], Sequence[str]]] = field(
        default_factory=list)
    csv_files: list[Path] = field(default_factory=list)
    wall_s: float = 0.0


@dataclass
class Context:
    """How studies run their independent cases (a concurrent.futures executor or serial)."""

    workers: int | None = None
    scheduler: str | None = None
    progress: bool = False
    _executor: Executor | None = None
    _close: Callable[[], None] | None = None

    def executor(self) -> Executor | None:
        if self._executor is None and self.workers != 1:
            if self.scheduler:
                from drillsim.analysis.sweep import dask_executor

                self._executor, self._close = dask_executor(self.scheduler)
            else:
                self._executor = ProcessPoolExecutor(max_workers=self.workers)
                self._close = lambda: self._executor.shutdown(wait=True)  # type: ignore[union-attr]
        return self._executor

    def close(self) -> None:
        if self._close is not None:
            self._close()
        self._executor = self._close = None

    def step_tests(self, tasks: Sequence[tuple[Case, dict[str, Any], dict[str, Any],
                                               dict[str, Any]]]) -> list[dict[str, Any]]:
        """Run ``(case, overrides, labels, step options)`` tasks; rows in task order."""
        from drillsim.analysis.sweep import run_point

        ex = self.executor()
        if ex is None:
            return [run_point(c, o, dict(lab), opt) for c, o, lab, opt in tasks]
        futures = [ex.submit(run_point, c, o, dict(lab), opt) for c, o, lab, opt in tasks]
        rows = []
        for fut, (_, _, lab, _) in zip(futures, tasks, strict=True):
            try:
                rows.append(fut.result())
            except Exception as exc:  # a worker died: report and go on
                rows.append({**lab, "error": f"{type(exc).__name__}: {exc}"})
        return rows


# --------------------------------------------------------------------------- helpers


def _f(v: Any, digits: int = 2) -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(x):
        return "—"
    return f"{x:,.{digits}f}"


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _bar_plot(rows: Sequence[dict[str, Any]], label: str, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [str(r[label]) for r in rows]
    cols = (("dead_time_s", "T_d"), ("time_constant_s", "τ"),
            ("analytical_time_constant_s", "analytical τ"))
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(rows) + 2), 4))
    for i, (c, lab) in enumerate(cols):
        ax.bar(x + (i - 1) * 0.27, [_num(r.get(c)) for r in rows], 0.27, label=lab)
    ax.set_xticks(x, names, fontsize=8)
    ax.set_ylabel("time [s]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def _step_rows(ctx: Context, cases: Sequence[tuple[str, Case, dict[str, Any]]],
               methods: Sequence[str] = ("position", "speed"), **opts: Any
               ) -> list[dict[str, Any]]:
    tasks = [(case, {}, {"case": name, "method": m}, {"method": m, **opts, **extra})
             for name, case, extra in cases for m in methods]
    return ctx.step_tests(tasks)


def _columns(rows: Sequence[dict[str, Any]], first: Sequence[str]) -> list[str]:
    cols = list(first)
    for r in rows:
        for c in r:
            if c not in cols and c in SUMMARY_COLS:
                cols.append(c)
    return cols



# --------------------------------------------------------------------------- markdown


def _md_table(rows: Sequence[dict[str, Any]], cols: Sequence[str]) -> str:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c, "")
            if isinstance(v, float):
                cells.append(_f(v, 3 if abs(v) < 100 else 0))
            else:
                cells.append(str(v).replace("|", "/"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


_INTRO = ("Generated by `python -m drillsim.studies --all --out docs/` (do not edit by hand; "
          "rerun it; `python -m drillsim.studies NAME --markdown --out docs/` reruns one study "
          "and replaces its section). Every number below is computed by that run. T_d and τ "
          "follow the thresholds of `docs/analysis.md` (2 % onset, 63.2 % point, FOPDT "
          "two-point correction); the analytical τ is thesis Eq. 57 from the simulated string "
          "delta torque. A check marked ✗ is a disagreement with the thesis or with the "
          "expectation, reported as it came out.")


def _summary_row(r: Report) -> str:
    ok = sum(c for _, c in r.checks)
    return f"| [{r.title}](#{r.name}) | {ok}/{len(r.checks)} | {r.wall_s:.1f} |"


def _section(r: Report, base: Path) -> list[str]:
    """One study's section of validation.md (from its anchor on)."""
    out = [f'<a id="{r.name}"></a>', "", f"## {r.title}", "", f"**Run.** {r.run}", "",
           f"**Expected.** {r.expected}", "", "**Observed.**", ""]
    out += [f"- {o}" for o in r.observed]
    out += ["", "**Checks.**", ""]
    out += [f"- {'✓' if ok else '✗'} {text}" for text, ok in r.checks]
    for fig in r.figures:
        rel = Path(fig).resolve().relative_to(base.resolve())
        out += ["", f"![{Path(fig).stem}]({rel.as_posix()})"]
    for title, rows, cols in r.tables:
        out += ["", f"*{title}*", "", _md_table(rows, cols)]
    if r.csv_files:
        out += ["", "Data: " + ", ".join(
            f"[{Path(p).name}]({Path(p).resolve().relative_to(base.resolve()).as_posix()})"
            for p in r.csv_files)]
    return out


def _document(rows: Sequence[str], sections: Sequence[Sequence[str]]) -> str:
    checks = [tuple(int(x) for x in row.split(" | ")[1].split("/")) for row in rows]
    n_ok, n_all = sum(c[0] for c in checks), sum(c[1] for c in checks)
    out = ["# Validation: the thesis's studies reproduced", "", _INTRO, "",
           f"Checks passed: **{n_ok} of {n_all}**.", "", "| study | checks | wall s |",
           "|---|---|---|", *rows]
    for sec in sections:
        out += ["", *sec]
    return "\n".join(out) + "\n"


def render_markdown(reports: Sequence[Report], md_path: Path) -> str:
    """validation.md: every figure and table, what was expected and what came out."""
    base = md_path.parent
    text = _document([_summary_row(r) for r in reports], [_section(r, base) for r in reports])
    atomic_write(md_path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return text


def update_markdown(reports: Sequence[Report], md_path: Path) -> str:
    """Replace the sections (and summary rows) of ``reports`` in an existing validation.md
    written by :func:`render_markdown`, keeping every other study's as it is; a study not
    in it yet is appended. Totals are recounted from the summary rows."""
    base = md_path.parent
    text = md_path.read_text(encoding="utf-8")
    head, *parts = text.split('\n<a id="')
    rows = [ln for ln in head.splitlines() if ln.startswith("| [")]
    names = [ln.split("](#", 1)[1].split(")", 1)[0] for ln in rows]
    sections = {p.split('"', 1)[0]: ('<a id="' + p).rstrip("\n").split("\n") for p in parts}
    if sorted(names) != sorted(sections):
        raise ValueError(f"{md_path}: summary rows and sections differ; rerun --all")
    for r in reports:
        if r.name not in sections:
            names.append(r.name)
            rows.append("")
        rows[names.index(r.name)] = _summary_row(r)
        sections[r.name] = _section(r, base)
    text = _document(rows, [sections[n] for n in names])
    atomic_write(md_path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return text
