"""Optional numba compilation. Set DRILLSIM_PURE_PYTHON=1 to run the same kernels uncompiled
(the reference path the tests compare the compiled one against)."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

PURE_PYTHON = os.environ.get("DRILLSIM_PURE_PYTHON", "") not in ("", "0")

try:  # numba is a declared dependency; the pure path also serves hosts without it
    if PURE_PYTHON:
        raise ImportError
    import numba

    def jit(func: Callable[..., Any]) -> Callable[..., Any]:
        """Compile ``func`` with numba (nopython, cached on disk where the package lives)."""
        return numba.njit(cache=True, nogil=True)(func)

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised with DRILLSIM_PURE_PYTHON=1

    def jit(func: Callable[..., Any]) -> Callable[..., Any]:
        return func

    HAVE_NUMBA = False
