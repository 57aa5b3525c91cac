"""The tool-face controller's (K, T_d, τ) while drilling ahead: looked up in a τ map computed for
the well before it is drilled, and (optionally) re-identified on the updated model in the
background, published with hysteresis so the controller is redesigned only when it matters.

**Inputs** (SI), one call of :meth:`ToolFaceTuner.update` per sample: time [s], bit depth and
hole depth [m MD], the sliding ROP set point [m/s, > 0 while sliding], the friction estimate
of :class:`drillsim.autotune.friction_estimator.FrictionEstimator` (μ_open: the newest open-hole
zone, μ_cased, and their 1σ).

* **Where.** The slide the values are for happens with the bit on bottom, so the map is read at
  the *hole* depth (the bit depth when the hole depth is 0 or not given: a tuner fed by bit
  depth alone). The bit depth is otherwise only checked (finite, >= 0).
* **ROP.** The last ROP set point above ``min_rop_m_s`` (a sliding set point); until there is
  one, ``default_rop_m_s``.
* **Friction.** μ_open is used when it is finite, in [0, 2] and its σ at most ``max_mu_sd``
  (the estimator has learnt the zone); otherwise the last accepted value is kept (at start:
  ``prior_mu_open``). The map has no μ_cased axis (it is computed at the case's cased factor);
  μ_cased enters the background slide tests only (same gate with ``max_mu_sd``).

**Source A: the τ map** (:class:`drillsim.analysis.tau_map.TauMap`; one
:func:`drillsim.analysis.slide_test.slide_step_test` per grid point of MD × sliding ROP ×
open-hole μ, :func:`compute_map`), stored as CSV (:func:`write_map_csv` / :func:`read_map_csv`:
``md_ft, rop_ft_per_h_set, mu_open, dead_time_s, time_constant_s, plant_gain``, ``#`` lines of
metadata on top). Inside the grid the lookup is :meth:`TauMap.lookup` (trilinear: a grid
point's own values exactly). *NaN grid points* (an invalid slide test) are filled, per
quantity, with the value of the nearest valid grid point (distance in grid steps, each axis
scaled by its own spacing; ties: the mean of the tied points) and listed in
:attr:`TauMapTable.filled`; a lookup is never NaN. *Outside the grid* (``policy``):

* ``"clamp"`` (default): each coordinate is clamped to the grid's range (the edge values; no
  number the map does not hold);
* ``"linear"``: first-order extrapolation from the edge cell along each axis that is outside,
  at most ``max_extrapolation`` of the edge cell's width beyond the edge (clamped beyond
  that); T_d and τ are kept >= 0 and K >= ``MIN_PLANT_GAIN``;
* ``"error"``: a DrillsimError naming the coordinate.

Every output says whether the point was outside (``outside``).

**Source B: slide tests on the updated model** (``background`` "process", "thread" or
"inline", and a ``case``): :func:`slide_test_point` — the slide step test on the case with the
bit on bottom at the current hole depth, the accepted μ_open and μ_cased, the estimated
open-hole profile if one is given (``open_hole_zones`` of :meth:`~ToolFaceTuner.update`;
otherwise μ_open everywhere in the open hole) and the current sliding ROP — is
submitted to a ``concurrent.futures`` executor (one test at a time) when no test has run yet,
when the hole is more than ``test_depth_m`` (a stand) deeper or shallower than at the last test,
or when μ_open moved by more than ``test_mu_change`` since it. The result arrives later (a
test simulates ~20 min of sliding: ~15–25 s of wall time on one core); each later
:meth:`~ToolFaceTuner.update` polls it. ``"inline"`` runs the test inside the update that
triggers it and uses it at once: deterministic, for a simulated rig where the test's wall time
(seconds) fits into the connection it stands for (minutes). A valid result then corrects the
map by ratio: the candidate is ``map(now) · test / map(at the test's point)`` per quantity
(the map gives the trend along the hole, the latest test the level); with no map, the latest
test itself. An invalid or failed test is counted and reported (``message``) and changes nothing.

**Hysteresis.** The candidate (K, T_d, τ) is *published* only when one of the three differs
from the published value by more than ``hysteresis`` (default 10 %) relative to
``max(|published|, scale)`` (scales: ``HYSTERESIS_SCALES``), and the first candidate always;
``retunes`` counts publications. The controller is therefore redesigned once per 10 % change,
not every sample (in the Appalachia map, where τ grows fivefold from 5,000 to 6,500 ft at
60 ft/h, 18 times over those 1,500 ft).
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from drillsim.analysis.tau_map import QUANTITIES, TauMap, map_from_rows
from drillsim.case import Case, load_case
from drillsim.errors import DrillsimError
from drillsim.units import FT, FT_PER_H

__all__ = ["AXES", "HYSTERESIS_SCALES", "MAP_COLUMNS", "MIN_PLANT_GAIN", "POLICIES",
           "TauMapTable", "ToolFaceTuner", "TunerOutput", "TunerSettings", "compute_map",
           "read_map_csv", "resolve_map", "slide_test_case", "slide_test_point",
           "write_map_csv"]

#: The map's axes, in TauMap order (MD [ft], sliding ROP set point [ft/h], open-hole μ [-]).
AXES = ("md_ft", "rop_ft_per_h_set", "mu_open")
#: The CSV's columns: the axes, then the quantities (units in the names).
MAP_COLUMNS = AXES + QUANTITIES
POLICIES = ("clamp", "linear", "error")
BACKGROUND = ("off", "process", "thread", "inline")
#: Smallest plant gain an extrapolation may give [-].
MIN_PLANT_GAIN = 0.05
#: Hysteresis compares a change with max(|published|, scale) [s, s, -].
HYSTERESIS_SCALES = {"dead_time_s": 1.0, "time_constant_s": 1.0, "plant_gain": 0.1}


# --------------------------------------------------------------------------- the map


@dataclass(frozen=True)
class TauMapTable:
    """A τ map ready for lookups: NaN grid points filled, the outside-the-grid policy.

    ``tau_map`` holds the filled values (no NaN); ``raw`` the map as computed; ``filled``
    one line per filled (point, quantity), e.g. "8000 ft / 120 ft/h / mu 0.4:
    time_constant_s from 6500 ft / 120 ft/h / mu 0.4, 8000 ft / 120 ft/h / mu 0.3";
    ``meta``: the CSV's ``# key: value`` lines (case, cased friction, ...).
    """

    tau_map: TauMap
    raw: TauMap
    filled: tuple[str, ...] = ()
    meta: Mapping[str, str] = field(default_factory=dict)
    policy: str = "clamp"
    max_extrapolation: float = 0.5

    @classmethod
    def from_map(cls, raw: TauMap, *, policy: str = "clamp", max_extrapolation: float = 0.5,
                 meta: Mapping[str, str] | None = None) -> TauMapTable:
        """Check ``raw`` (>= 2 strictly increasing values per axis, some valid point per
        quantity), fill its NaN points; ``policy`` and ``max_extrapolation`` as the module
        docstring."""
        if policy not in POLICIES:
            raise DrillsimError(f"policy must be one of {', '.join(POLICIES)}, got {policy!r}",
                                where="policy")
        if not (math.isfinite(max_extrapolation) and max_extrapolation >= 0.0):
            raise DrillsimError(f"must be finite and >= 0, got {max_extrapolation!r}",
                                where="max_extrapolation")
        axes = [np.asarray(a, dtype=float) for a in (raw.md_ft, raw.rop_ft_per_h, raw.mu_open)]
        for name, axis in zip(AXES, axes, strict=True):
            if axis.size < 2 or not np.all(np.isfinite(axis)) or np.any(np.diff(axis) <= 0):
                raise DrillsimError("a map axis needs >= 2 finite, increasing values, got "
                                    f"{axis.tolist()}", where=name)
        values, filled = {}, []
        for q in QUANTITIES:
            if q not in raw.values:
                raise DrillsimError("the map lacks this quantity", where=q)
            grid = np.asarray(raw.values[q], dtype=float)
            if grid.shape != tuple(a.size for a in axes):
                raise DrillsimError(f"shape {grid.shape} does not fit the axes", where=q)
            values[q], lines = _fill_nearest(grid, axes, q)
            filled.extend(lines)
        tmap = TauMap(axes[0], axes[1], axes[2], values)
        return cls(tmap, raw, tuple(filled), dict(meta or {}), policy, float(max_extrapolation))

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = self.tau_map
        return m.md_ft, m.rop_ft_per_h, m.mu_open

    def lookup(self, md_ft: float, rop_ft_per_h: float, mu_open: float
               ) -> tuple[dict[str, float], bool]:
        """(values of QUANTITIES, outside the grid) at a point, by the table's policy."""
        point = (float(md_ft), float(rop_ft_per_h), float(mu_open))
        for name, x in zip(AXES, point, strict=True):
            if not math.isfinite(x):
                raise DrillsimError(f"must be finite, got {x!r}", where=name)
        axes = self.axes
        outside = [not (a[0] <= x <= a[-1]) for a, x in zip(axes, point, strict=True)]
        if not any(outside):
            return self.tau_map.lookup(*point), False
        if self.policy == "error":
            i = outside.index(True)
            a = axes[i]
            raise DrillsimError(f"{point[i]:g} outside the map [{a[0]:g}, {a[-1]:g}]",
                                where=AXES[i])
        clamped = [min(max(x, a[0]), a[-1]) for a, x in zip(axes, point, strict=True)]
        base = self.tau_map.lookup(*clamped)
        if self.policy == "clamp":
            return base, True
        out = dict(base)
        for i, (a, x) in enumerate(zip(axes, point, strict=True)):
            if not outside[i]:
                continue
            # the edge cell along axis i: its far side, and how far beyond the edge x is
            lo = x < a[0]
            inner = a[1] if lo else a[-2]
            width = abs(a[1] - a[0]) if lo else abs(a[-1] - a[-2])
            reach = min(abs(x - clamped[i]), self.max_extrapolation * width)
            other = list(clamped)
            other[i] = inner
            far = self.tau_map.lookup(*other)
            for q in QUANTITIES:
                out[q] += (base[q] - far[q]) * reach / width
        out["dead_time_s"] = max(out["dead_time_s"], 0.0)
        out["time_constant_s"] = max(out["time_constant_s"], 0.0)
        out["plant_gain"] = max(out["plant_gain"], MIN_PLANT_GAIN)
        return out, True


def _fill_nearest(grid: np.ndarray, axes: Sequence[np.ndarray], q: str
                  ) -> tuple[np.ndarray, list[str]]:
    """NaN points of ``grid`` set to the nearest valid point (grid steps; ties: mean)."""
    good = np.isfinite(grid)
    if not good.any():
        raise DrillsimError("no valid grid point", where=q)
    out = grid.copy()
    idx_good = np.argwhere(good)
    lines = []
    for bad in np.argwhere(~good):
        d = np.sqrt(np.sum((idx_good - bad) ** 2, axis=1))
        near = idx_good[np.abs(d - d.min()) <= 1e-12]
        out[tuple(bad)] = float(np.mean([grid[tuple(n)] for n in near]))
        lines.append(f"{_label(axes, bad)}: {q} from "
                     + ", ".join(_label(axes, n) for n in near))
    return out, lines


def _label(axes: Sequence[np.ndarray], index: Iterable[int]) -> str:
    i, j, k = (int(v) for v in index)
    return f"{axes[0][i]:g} ft / {axes[1][j]:g} ft/h / mu {axes[2][k]:g}"


def resolve_map(name: str | Path, relative_to: Path | None = None) -> Path:
    """A map CSV by path (absolute, relative to ``relative_to``, to the working directory) or
    by the name of a bundled map (``examples/tau_maps``: ``appalachia_slide``, the ``tau_map``
    study's map of the Appalachia well)."""
    from drillsim import resources

    raw = Path(name)
    folder = Path(resources.EXAMPLES_DIR) / "tau_maps"
    candidates = [raw] if raw.is_absolute() else (
        ([relative_to / raw] if relative_to is not None else [])
        + [Path.cwd() / raw, folder / raw, folder / (raw.name + ".csv")])
    for path in candidates:
        if path.is_file():
            return path
    names = ", ".join(sorted(p.stem for p in folder.glob("*.csv")))
    raise DrillsimError(f"no such tau map (looked in: {', '.join(map(str, candidates))}); "
                        f"bundled maps: {names}", str(name))


def write_map_csv(path: str | Path, tmap: TauMap, meta: Mapping[str, Any] | None = None
                  ) -> Path:
    """Write ``tmap`` (raw: NaN stays NaN) as the tuner's CSV: ``# key: value`` lines, then
    MAP_COLUMNS, one row per grid point (MD slowest, μ fastest)."""
    from drillsim.timeseries import atomic_write

    out = Path(path)

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            for key, value in (meta or {}).items():
                fh.write(f"# {key}: {value}\n")
            w = csv.writer(fh)
            w.writerow(MAP_COLUMNS)
            for i, md in enumerate(tmap.md_ft):
                for j, rop in enumerate(tmap.rop_ft_per_h):
                    for k, mu in enumerate(tmap.mu_open):
                        w.writerow([repr(float(md)), repr(float(rop)), repr(float(mu))]
                                   + [repr(float(tmap.values[q][i, j, k])) for q in QUANTITIES])

    atomic_write(out, write)
    return out


def read_map_csv(path: str | Path, *, policy: str = "clamp", max_extrapolation: float = 0.5
                 ) -> TauMapTable:
    """Read a map CSV (:func:`write_map_csv`; the ``tau_map`` study's CSV too, whose other
    columns are ignored). Errors name the file, the row and the rule: a missing column, a
    value that is not a number (quantities: empty or "nan" is an invalid point), a point
    twice, a grid with a point missing."""
    src = Path(path)
    try:
        text = src.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise DrillsimError(f"cannot read the tau map ({exc.strerror})", str(src)) from None
    meta: dict[str, str] = {}
    lines = text.splitlines()
    body_start = 0
    for n, line in enumerate(lines):
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep:
                meta[key.strip()] = value.strip()
            body_start = n + 1
        elif line.strip():
            break
    reader = csv.DictReader(lines[body_start:])
    missing = [c for c in MAP_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise DrillsimError(f"missing column(s) {', '.join(missing)} (needs "
                            f"{', '.join(MAP_COLUMNS)})", str(src), "header")
    rows, seen = [], set()
    for n, r in enumerate(reader, start=body_start + 2):
        row: dict[str, Any] = {}
        for c in MAP_COLUMNS:
            raw = (r.get(c) or "").strip()
            if c in QUANTITIES and raw.lower() in ("", "nan"):
                row[c] = math.nan
                continue
            try:
                v = float(raw)
            except ValueError:
                raise DrillsimError(f"{c} = {raw!r} is not a number", str(src),
                                    f"row {n}") from None
            if not math.isfinite(v):
                raise DrillsimError(f"{c} must be finite", str(src), f"row {n}")
            row[c] = v
        key = tuple(row[c] for c in AXES)
        if key in seen:
            raise DrillsimError(f"grid point {key} appears twice", str(src), f"row {n}")
        seen.add(key)
        rows.append(row)
    if not rows:
        raise DrillsimError("no grid points", str(src))
    sizes = [len({r[c] for r in rows}) for c in AXES]
    if math.prod(sizes) != len(rows):
        raise DrillsimError(f"not a full grid: {len(rows)} points for {sizes[0]} MD x "
                            f"{sizes[1]} ROP x {sizes[2]} mu values", str(src))
    try:
        return TauMapTable.from_map(map_from_rows(rows), policy=policy,
                                    max_extrapolation=max_extrapolation, meta=meta)
    except DrillsimError as exc:
        raise DrillsimError(exc.rule, str(src), exc.where) from None


# --------------------------------------------------------------------------- slide tests


def slide_test_case(case: Case | str, md_ft: float, mu_open: float,
                    mu_cased: float | None = None,
                    open_hole_intervals: Sequence[Sequence[float]] | None = None) -> Case:
    """``case`` as a slide test runs it: bit and hole at ``md_ft``, open-hole factor
    ``mu_open`` (cased ``mu_cased`` if given), ``friction.intervals`` replaced by
    ``open_hole_intervals`` (``[[top_md_ft, bottom_md_ft, mu], ...]``, e.g. an estimated
    profile; ``mu_open`` outside them) or emptied, so a profile the case carries (a plant's
    truth) never enters the test."""
    base = load_case(case) if isinstance(case, str) else case
    intervals = [[float(a), float(b), float(m)] for a, b, m in (open_hole_intervals or [])]
    overrides: dict[str, Any] = {"string.bit_depth_ft": float(md_ft),
                                 "well.hole_depth_ft": float(md_ft),
                                 "friction.open_hole": float(mu_open),
                                 "friction.intervals": intervals}
    if mu_cased is not None:
        overrides["friction.cased"] = float(mu_cased)
    return base.with_overrides(overrides)


def slide_test_point(case: Case | str, md_ft: float, rop_ft_per_h: float, mu_open: float,
                     mu_cased: float | None = None, dt_s: float = 0.005,
                     observe_s: float = 900.0,
                     open_hole_intervals: Sequence[Sequence[float]] | None = None
                     ) -> dict[str, Any]:
    """One grid point / background test: the sliding step test on :func:`slide_test_case`;
    the row of the ``tau_map`` study (``md_ft``, ``rop_ft_per_h_set``, ``mu_open``,
    ``mu_cased``, ``open_hole_intervals`` if given, the test's summary, ``wall_s``; ``error``
    if it failed). Module level: a worker function."""
    from drillsim.analysis.slide_test import slide_step_test

    started = time.perf_counter()
    labels: dict[str, Any] = {"md_ft": float(md_ft), "rop_ft_per_h_set": float(rop_ft_per_h),
                              "mu_open": float(mu_open), "mu_cased": mu_cased}
    if open_hole_intervals:
        labels["open_hole_intervals"] = [list(z) for z in open_hole_intervals]
    try:
        test_case = slide_test_case(case, md_ft, mu_open, mu_cased, open_hole_intervals)
        res = slide_step_test(test_case, rop_ft_per_h=float(rop_ft_per_h), dt=dt_s,
                              observe_s=observe_s)
        row = {**labels, **res.summary()}
    except Exception as exc:  # report the failing point and keep the others
        row = {**labels, "valid": False, "error": f"{type(exc).__name__}: {exc}"}
    row["wall_s"] = time.perf_counter() - started
    return row


def compute_map(case: Case | str, md_ft: Sequence[float], rop_ft_per_h: Sequence[float],
                mu_open: Sequence[float], workers: int = 1, *, mu_cased: float | None = None,
                dt_s: float = 0.005, observe_s: float = 900.0,
                test_function: Callable[..., dict[str, Any]] | None = None
                ) -> tuple[TauMap, list[dict[str, Any]]]:
    """The τ map of ``case`` on the grid md_ft × rop_ft_per_h × mu_open (one
    :func:`slide_test_point` each, or ``test_function`` with its signature, on ``workers``
    processes); returns the map (NaN at invalid or failed points) and the rows. About
    15–25 s of one core per point at the defaults."""
    test = test_function or slide_test_point
    grid = [(float(md), float(rop), float(mu)) for md in md_ft for rop in rop_ft_per_h
            for mu in mu_open]
    if not grid:
        raise DrillsimError("empty grid", where="compute_map")
    if workers <= 1:
        rows = [test(case, *g, mu_cased, dt_s, observe_s) for g in grid]
    else:
        with cf.ProcessPoolExecutor(max_workers=int(workers)) as ex:
            futures = [ex.submit(test, case, *g, mu_cased, dt_s, observe_s) for g in grid]
            rows = [f.result() for f in futures]
    clean = [{**r, **{q: (r.get(q) if r.get("valid") is True else math.nan)
                      for q in QUANTITIES}} for r in rows]
    return map_from_rows(clean), rows


# --------------------------------------------------------------------------- the tuner


@dataclass(frozen=True)
class TunerSettings:
    """Tuning of the tuner (SI; the module docstring gives each rule)."""

    policy: str = "clamp"
    max_extrapolation: float = 0.5  # "linear": fraction of the edge cell
    hysteresis: float = 0.10  # relative change that publishes new values
    max_mu_sd: float = 0.05  # friction estimates with a larger 1σ are not used
    prior_mu_open: float = 0.3  # μ_open until the estimator gives a usable one
    prior_mu_cased: float | None = None  # None: the case's
    default_rop_m_s: float = 60.0 * FT_PER_H
    min_rop_m_s: float = 1.0 * FT_PER_H  # a smaller set point is not sliding
    background: str = "off"  # slide tests: "off", "process", "thread" or "inline"
    test_depth_m: float = 90.0 * FT  # a stand: re-test after the hole moved this far
    test_mu_change: float = 0.03  # ... or μ_open moved this much
    test_dt_s: float = 0.005
    test_observe_s: float = 900.0

    def check(self) -> None:
        """Raise DrillsimError naming the first setting out of range."""
        where = "tuner settings"
        if self.policy not in POLICIES:
            raise DrillsimError(f"policy must be one of {', '.join(POLICIES)}, got "
                                f"{self.policy!r}", where)
        if self.background not in BACKGROUND:
            raise DrillsimError(f"background must be one of {', '.join(BACKGROUND)}, got "
                                f"{self.background!r}", where)
        for name in ("max_extrapolation", "hysteresis", "min_rop_m_s", "test_mu_change"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise DrillsimError(f"{name} must be a finite number >= 0, got {v!r}", where)
        for name in ("max_mu_sd", "default_rop_m_s", "test_depth_m", "test_dt_s",
                     "test_observe_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise DrillsimError(f"{name} must be a finite number > 0, got {v!r}", where)
        for name in ("prior_mu_open", "prior_mu_cased"):
            v = getattr(self, name)
            if v is None and name == "prior_mu_cased":
                continue
            if not (isinstance(v, int | float) and 0.0 <= v <= 2.0):
                raise DrillsimError(f"{name} must be in [0, 2], got {v!r}", where)


@dataclass(frozen=True)
class TunerOutput:
    """What the tuner publishes (SI) and why.

    ``plant_gain``, ``dead_time_s``, ``time_constant_s``: the published values (NaN before
    the first); ``candidate``: this sample's values before hysteresis; ``retunes``:
    publications so far; ``published``: this sample published; ``source``: "map",
    "map+test", "test" or "none" (no map and no test yet); ``outside``: the map point was
    outside the grid; ``md_ft``, ``rop_ft_per_h``, ``mu_open``, ``mu_cased``: the point used;
    ``tests_started`` / ``tests_done`` / ``tests_failed`` and ``test_running``: source B;
    ``message``: this sample's problems (a friction estimate not used, a test that arrived
    invalid), "" if none.
    """

    plant_gain: float
    dead_time_s: float
    time_constant_s: float
    candidate: dict[str, float]
    retunes: int
    published: bool
    source: str
    outside: bool
    md_ft: float
    rop_ft_per_h: float
    mu_open: float
    mu_cased: float
    tests_started: int = 0
    tests_done: int = 0
    tests_failed: int = 0
    test_running: bool = False
    message: str = ""

    def as_tuple(self) -> tuple[float, float, float]:
        """(K [-], T_d [s], τ [s])."""
        return self.plant_gain, self.dead_time_s, self.time_constant_s


class ToolFaceTuner:
    """(K, T_d, τ) for the tool-face controller from depth, ROP and friction (module
    docstring).

    ``table``: a :class:`TauMapTable` (or a path to a map CSV, read with the settings'
    policy), or None for background tests only. ``case``: the case (or bundled name) the
    background tests run on (needed when ``settings.background`` is not "off").
    ``executor``: a ``concurrent.futures.Executor`` for the tests (default: one worker
    process or thread, made at the first test; :meth:`close` shuts down only an executor
    the tuner made). ``test_function``: the test (default :func:`slide_test_point`; same
    signature, for tests of the tuner).
    """

    def __init__(self, table: TauMapTable | str | Path | None,
                 settings: TunerSettings | None = None, *, case: Case | str | None = None,
                 executor: cf.Executor | None = None,
                 test_function: Callable[..., dict[str, Any]] | None = None) -> None:
        self.settings = settings or TunerSettings()
        self.settings.check()
        s = self.settings
        if isinstance(table, str | Path):
            table = read_map_csv(resolve_map(table), policy=s.policy,
                                 max_extrapolation=s.max_extrapolation)
        elif table is not None and (table.policy, table.max_extrapolation) != (
                s.policy, s.max_extrapolation):
            table = replace(table, policy=s.policy, max_extrapolation=s.max_extrapolation)
        self.table = table
        self.case = load_case(case) if isinstance(case, str) else case
        if s.background != "off" and self.case is None:
            raise DrillsimError("background slide tests need a case", where="tuner settings")
        if table is None and s.background == "off":
            raise DrillsimError("needs a tau map or background slide tests",
                                where="tuner settings")
        self._executor = executor
        self._own_executor = False
        self._test_function = test_function or slide_test_point
        self._future: cf.Future | None = None
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Nothing published, no tests; the priors."""
        s = self.settings
        cased = s.prior_mu_cased
        if cased is None:
            cased = float(self.case.value("friction", "cased")) if self.case else math.nan
        self._s: dict[str, Any] = {
            "published": None,  # dict of QUANTITIES or None
            "retunes": 0,
            "rop_m_s": s.default_rop_m_s,
            "mu_open": s.prior_mu_open,
            "mu_cased": cased,
            "test": None,  # the latest valid test row (axes + QUANTITIES)
            "test_request": None,  # [md_ft, mu_open] of the latest test submitted
            "zones_ft": None,  # the latest open-hole profile [[top_ft, bottom_ft, mu], ...]
            "tests_started": 0, "tests_done": 0, "tests_failed": 0,
            "message": "",
        }
        self._future = None

    def get_state(self) -> dict[str, Any]:
        """The tuner's state (JSON-serialisable). A test still running is not in it: after
        :meth:`set_state` it is forgotten, and the next trigger starts a new one."""
        import copy

        return copy.deepcopy(self._s)

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        import copy

        missing = set(self._s) - set(state)
        if missing:
            raise DrillsimError(f"state lacks {sorted(missing)}", where="ToolFaceTuner.set_state")
        self._s = copy.deepcopy(dict(state))
        self._future = None

    def close(self) -> None:
        """Stop a test that is running (its result is dropped) and shut down an executor the
        tuner made."""
        if self._future is not None:
            self._future.cancel()
            self._future = None
        if self._own_executor and self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)  # a process: killed
            self._executor = None
            self._own_executor = False

    # ------------------------------------------------------------------ the sample
    def update(self, time_s: float, bit_depth_m: float, hole_depth_m: float,
               rop_setpoint_m_s: float, mu_open: float, mu_cased: float = math.nan,
               mu_open_sd: float = 0.0, mu_cased_sd: float = 0.0,
               open_hole_zones: Sequence[Sequence[float]] | None = None) -> TunerOutput:
        """One sample (SI; module docstring); returns what is published now.
        ``open_hole_zones``: the estimated open-hole profile ``[(top_m, bottom_m, mu), ...]``
        for the slide tests (source B) only; the map is read at ``mu_open``."""
        s, st = self.settings, self._s
        for name, v in (("time_s", time_s), ("bit_depth_m", bit_depth_m),
                        ("hole_depth_m", hole_depth_m)):
            if not (math.isfinite(v) and (name == "time_s" or v >= 0.0)):
                raise DrillsimError(f"must be finite{'' if name == 'time_s' else ' and >= 0'}, "
                                    f"got {v!r}", where=name)
        md_ft = (hole_depth_m if hole_depth_m > 0.0 else bit_depth_m) / FT
        if math.isfinite(rop_setpoint_m_s) and rop_setpoint_m_s > s.min_rop_m_s:
            st["rop_m_s"] = float(rop_setpoint_m_s)
        notes = []
        if _usable(mu_open, mu_open_sd, s.max_mu_sd):
            st["mu_open"] = float(mu_open)
        elif not math.isnan(mu_open):
            notes.append(f"mu_open {mu_open:g} (sd {mu_open_sd:g}) not used")
        if _usable(mu_cased, mu_cased_sd, s.max_mu_sd):
            st["mu_cased"] = float(mu_cased)
        if open_hole_zones is not None:
            st["zones_ft"] = _zones_ft(open_hole_zones)
        rop_fph = st["rop_m_s"] / FT_PER_H
        arrived = self._poll()
        if arrived:
            notes.append(arrived)
        self._maybe_test(md_ft, rop_fph)
        if s.background == "inline":
            arrived = self._poll()
            if arrived:
                notes.append(arrived)
        cand, source, outside = self._candidate(md_ft, rop_fph, st["mu_open"])
        published = False
        if cand is not None and _changed(st["published"], cand, s.hysteresis):
            st["published"] = dict(cand)
            st["retunes"] += 1
            published = True
        st["message"] = "; ".join(notes)
        pub = st["published"] or dict.fromkeys(QUANTITIES, math.nan)
        return TunerOutput(
            plant_gain=pub["plant_gain"], dead_time_s=pub["dead_time_s"],
            time_constant_s=pub["time_constant_s"],
            candidate=dict(cand) if cand else dict.fromkeys(QUANTITIES, math.nan),
            retunes=st["retunes"], published=published, source=source, outside=outside,
            md_ft=md_ft, rop_ft_per_h=rop_fph, mu_open=st["mu_open"], mu_cased=st["mu_cased"],
            tests_started=st["tests_started"], tests_done=st["tests_done"],
            tests_failed=st["tests_failed"], test_running=self._future is not None,
            message=st["message"])

    def update_from_estimate(self, time_s: float, bit_depth_m: float, hole_depth_m: float,
                             rop_setpoint_m_s: float, estimate: Any) -> TunerOutput:
        """:meth:`update` with a :class:`drillsim.autotune.friction_estimator.Estimate`."""
        return self.update(time_s, bit_depth_m, hole_depth_m, rop_setpoint_m_s,
                           estimate.mu_open, estimate.mu_cased, estimate.mu_open_sd,
                           estimate.mu_cased_sd)

    def lookup(self, md_ft: float, rop_ft_per_h: float, mu_open: float
               ) -> tuple[dict[str, float], bool]:
        """The map's (corrected, if a test is in) values at a point, and whether it was
        outside the grid; no hysteresis, no state change."""
        cand, _, outside = self._candidate(md_ft, rop_ft_per_h, mu_open)
        if cand is None:
            raise DrillsimError("no map and no test result yet", where="ToolFaceTuner.lookup")
        return cand, outside

    # ------------------------------------------------------------------ internals
    def _candidate(self, md_ft: float, rop_fph: float, mu: float
                   ) -> tuple[dict[str, float] | None, str, bool]:
        test = self._s["test"]
        if self.table is None:
            if test is None:
                return None, "none", False
            return {q: float(test[q]) for q in QUANTITIES}, "test", False
        vals, outside = self.table.lookup(md_ft, rop_fph, mu)
        if test is None:
            return vals, "map", outside
        at, _ = self.table.lookup(test["md_ft"], test["rop_ft_per_h_set"], test["mu_open"])
        out = {}
        for q in QUANTITIES:
            ratio = float(test[q]) / at[q] if at[q] > 0.0 else 1.0
            out[q] = vals[q] * ratio
        return out, "map+test", outside

    def _maybe_test(self, md_ft: float, rop_fph: float) -> None:
        s, st = self.settings, self._s
        if s.background == "off" or self._future is not None:
            return
        req = st["test_request"]
        due = (req is None or abs(md_ft - req[0]) * FT > s.test_depth_m
               or abs(st["mu_open"] - req[1]) > s.test_mu_change)
        if not due:
            return
        if self._executor is None:
            self._executor = {"process": _WorkerProcess, "inline": _InlineExecutor}.get(
                s.background, lambda: cf.ThreadPoolExecutor(max_workers=1))()
            self._own_executor = True
        cased = st["mu_cased"] if math.isfinite(st["mu_cased"]) else None
        st["test_request"] = [md_ft, st["mu_open"]]
        st["tests_started"] += 1
        profile = ({"open_hole_intervals": st["zones_ft"]} if st.get("zones_ft") else {})
        self._future = self._executor.submit(self._test_function, self.case, md_ft, rop_fph,
                                             st["mu_open"], cased, s.test_dt_s,
                                             s.test_observe_s, **profile)

    def _poll(self) -> str:
        """Take a finished test's result; returns the problem with it ("" if none)."""
        st = self._s
        f = self._future
        if f is None or not f.done():
            return ""
        self._future = None
        st["tests_done"] += 1
        try:
            row = f.result()
        except Exception as exc:  # a worker that died: counted and reported
            row = {"valid": False, "error": f"{type(exc).__name__}: {exc}"}
        vals = [row.get(q) for q in QUANTITIES]
        ok = (row.get("valid") is True and all(isinstance(v, int | float) and math.isfinite(v)
                                               for v in vals)
              and row["plant_gain"] > 0.0 and row["dead_time_s"] >= 0.0
              and row["time_constant_s"] >= 0.0)
        if not ok:
            st["tests_failed"] += 1
            why = row.get("invalid_reason") or row.get("error") or "not valid"
            return f"slide test at {row.get('md_ft', math.nan):.0f} ft not used: {why}"
        st["test"] = {**{a: float(row[a]) for a in AXES},
                      **{q: float(row[q]) for q in QUANTITIES}}
        return ""


class _InlineExecutor(cf.Executor):
    """Runs each submitted call at once, in the caller (``background = "inline"``)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        future: cf.Future = cf.Future()
        future.set_running_or_notify_cancel()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # reported by _poll like a worker's failure
            future.set_exception(exc)
        return future


def _zones_ft(zones: Sequence[Sequence[float]]) -> list[list[float]]:
    """An open-hole profile [(top_m, bottom_m, mu)] checked and in ft, for the slide test;
    an infinite bottom (the last zone continues below) is kept as the survey's end by the
    case (1e6 ft)."""
    out = []
    for i, z in enumerate(zones):
        if len(z) != 3:
            raise DrillsimError(f"zone {i} must be (top_m, bottom_m, mu), got {z!r}",
                                where="open_hole_zones")
        top, bottom, mu = (float(v) for v in z)
        if not (math.isfinite(top) and top >= 0.0 and bottom > top and 0.0 <= mu <= 2.0):
            raise DrillsimError(f"zone {i} needs 0 <= top < bottom and mu in [0, 2], got "
                                f"{z!r}", where="open_hole_zones")
        out.append([top / FT, min(bottom / FT, 1e6), mu])
    return out


class _WorkerProcess(cf.Executor):
    """One worker process (``multiprocessing.Pool``) behind the Executor interface; unlike a
    ProcessPoolExecutor, :meth:`shutdown` kills the worker at once (a test still running
    included), so a master that ends the FMU and leaves with ``os._exit`` leaves no idle
    worker behind."""

    def __init__(self) -> None:
        import multiprocessing
        import os

        self._pool = multiprocessing.get_context().Pool(
            processes=1, initializer=_exit_with_parent, initargs=(os.getpid(),))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        future: cf.Future = cf.Future()
        future.set_running_or_notify_cancel()

        def done(result: Any) -> None:
            if not future.done():
                future.set_result(result)

        def failed(exc: BaseException) -> None:
            if not future.done():
                future.set_exception(exc)

        self._pool.apply_async(fn, args, kwargs, callback=done, error_callback=failed)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.terminate()
        self._pool.join()


def _exit_with_parent(parent_pid: int) -> None:
    """In a worker: end the process once its parent is gone (a master that never
    terminated the FMU), checked every second by a daemon thread."""
    import os
    import threading

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def _usable(mu: float, sd: float, max_sd: float) -> bool:
    return (math.isfinite(mu) and 0.0 <= mu <= 2.0 and math.isfinite(sd)
            and 0.0 <= sd <= max_sd)


def _changed(published: Mapping[str, float] | None, cand: Mapping[str, float],
             hysteresis: float) -> bool:
    if published is None:
        return True
    return any(abs(cand[q] - published[q]) > hysteresis * max(abs(published[q]),
                                                              HYSTERESIS_SCALES[q])
               for q in QUANTITIES)
