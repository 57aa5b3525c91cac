"""TEST ORACLE (plain Python, not shipped): the telemetry the engine's ds_mwd was ported from.

MWD tool-face telemetry: sampled every update period, each sample seen a latency later.

Sample k is taken at ``t_k = k·update_period_s`` (k = 0, 1, ...) and becomes visible at
``t_k + latency_s``; at time t the reported tool face is the newest visible sample. Before
the first sample arrives the telemetry reports ``initial_deg`` (given at construction).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any

from drillsim.errors import DrillsimError

__all__ = ["MwdTelemetry"]


def _wrap360(x: float) -> float:
    y = x % 360.0
    return 0.0 if y >= 360.0 else y


class MwdTelemetry:
    """Sampled, late tool face as the MWD tool reports it.

    ``step(t_s, true_tool_face_deg)`` is called with non-decreasing times. The true tool face
    at a sample time ``t_k`` that falls between two calls is interpolated linearly between
    them along the shorter way round the circle (exact when a call lands on ``t_k``, within a
    time tolerance of 1e-9·max(1, |t|) s; the tool face must turn < 180° between calls);
    ``interpolate=False`` takes the value of the first call at or after ``t_k`` instead.
    Samples before the first call take the first call's value. Times compare with the same
    tolerance, so a sample at 20 s with 5 s latency is visible at t = 25 s even if t was
    accumulated from steps with round-off.

    Attributes after each step: ``new_sample`` (True if the reported sample changed in this
    step) and ``sample_index`` (index k of the reported sample, −1 before the first).
    State (``get_state``) is a JSON-serialisable dict.
    """

    def __init__(
        self,
        update_period_s: float,
        latency_s: float,
        initial_deg: float = 0.0,
        interpolate: bool = True,
    ) -> None:
        p, lat, init = float(update_period_s), float(latency_s), float(initial_deg)
        if not math.isfinite(p) or p <= 0.0:
            raise DrillsimError(
                f"must be finite and > 0 s, got {update_period_s!r}", where="mwd_update_period"
            )
        if not math.isfinite(lat) or lat < 0.0:
            raise DrillsimError(
                f"must be finite and >= 0 s, got {latency_s!r}", where="mwd_latency"
            )
        if not math.isfinite(init):
            raise DrillsimError(f"must be finite, got {initial_deg!r}", where="initial_deg")
        self.update_period_s = p
        self.latency_s = lat
        self.initial_deg = init
        self.interpolate = bool(interpolate)
        self.reset()

    def reset(self) -> None:
        """Back to before the first call."""
        self._next_k = 0  # index of the next sample to take
        self._t_prev: float | None = None
        self._v_prev = 0.0
        self._pending: deque[tuple[float, float, int]] = deque()  # (t_visible, value, k)
        self.reported_deg = self.initial_deg
        self.sample_index = -1
        self.new_sample = False

    @staticmethod
    def _eps(t: float) -> float:
        return 1e-9 * max(1.0, abs(t))

    def _value_at(self, t_k: float, t: float, v: float) -> float:
        """True tool face at sample time t_k <= t from the previous and the current call."""
        tp = self._t_prev
        if tp is None or not self.interpolate or t - tp <= self._eps(t) or t_k >= t:
            return v
        if t_k <= tp:
            return self._v_prev
        d = (v - self._v_prev + 180.0) % 360.0 - 180.0
        return _wrap360(self._v_prev + d * (t_k - tp) / (t - tp))

    def step(self, t_s: float, true_tool_face_deg: float) -> float:
        """Feed the true tool face [deg] at time ``t_s`` [s]; return the reported one [deg]."""
        t, v = float(t_s), float(true_tool_face_deg)
        if not math.isfinite(t):
            raise DrillsimError(f"time must be finite, got {t_s!r}", where="MwdTelemetry.step")
        if not math.isfinite(v):
            raise DrillsimError(
                f"tool face must be finite, got {true_tool_face_deg!r}", where="tool_face"
            )
        eps = self._eps(t)
        if self._t_prev is not None and t < self._t_prev - eps:
            raise DrillsimError(
                f"time went backwards ({t!r} after {self._t_prev!r})", where="MwdTelemetry.step"
            )
        p, lat = self.update_period_s, self.latency_s
        old_index = self.sample_index
        # Samples taken earlier and now visible.
        while self._pending and self._pending[0][0] <= t + eps:
            _, value, k = self._pending.popleft()
            self.reported_deg, self.sample_index = value, k
        # New samples up to t: only the newest of those already visible matters.
        k_last = math.floor((t + eps) / p)
        if k_last >= self._next_k:
            k_vis = math.floor((t + eps - lat) / p)
            if k_vis >= self._next_k:
                self.reported_deg = self._value_at(k_vis * p, t, v)
                self.sample_index = k_vis
                self._pending.clear()
            for k in range(max(self._next_k, k_vis + 1), k_last + 1):
                self._pending.append((k * p + lat, self._value_at(k * p, t, v), k))
            self._next_k = k_last + 1
        self._t_prev, self._v_prev = t, v
        self.new_sample = self.sample_index != old_index
        return self.reported_deg

    def get_state(self) -> dict[str, Any]:
        """JSON-serialisable state."""
        return {
            "next_k": self._next_k,
            "t_prev": self._t_prev,
            "v_prev": self._v_prev,
            "pending": [list(x) for x in self._pending],
            "reported_deg": self.reported_deg,
            "sample_index": self.sample_index,
            "new_sample": self.new_sample,
        }

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        keys = ("next_k", "t_prev", "v_prev", "pending", "reported_deg", "sample_index")
        missing = [k for k in keys if k not in state]
        if missing:
            raise DrillsimError(f"state lacks {missing}", where="MwdTelemetry.set_state")
        self._next_k = int(state["next_k"])
        tp = state["t_prev"]
        self._t_prev = None if tp is None else float(tp)
        self._v_prev = float(state["v_prev"])
        self._pending = deque((float(a), float(b), int(c)) for a, b, c in state["pending"])
        self.reported_deg = float(state["reported_deg"])
        self.sample_index = int(state["sample_index"])
        self.new_sample = bool(state.get("new_sample", False))
