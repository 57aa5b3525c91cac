"""The numba-compiled kernel and the same source run as plain Python agree (1e-9)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

SCRIPT = r"""
import json
from drillsim._jit import HAVE_NUMBA
from drillsim.case import load_case
from drillsim.simulator import Simulation
case = load_case("well_lateral").with_overrides({"well.hole_depth_ft": 5000.0,
                                                  "friction.static_to_kinetic_ratio": 1.3})
sim = Simulation(case)
hook = sim.static_hook_load_n
trace = []
# on bottom, motor running, WOB building, top drive breaking the string loose: every branch
for k in range(80):
    out = sim.step(hook - min(5000.0 * k, 150e3), 6000.0, 0.02, 0.01)
    trace.append([out["tool_face"], out["wob"], out["surface_torque"], out["bit_speed"]])
print(json.dumps({"numba": HAVE_NUMBA, "trace": trace, "state": sim.get_state()}))
"""


def _run(pure: bool) -> dict:
    env = dict(os.environ)
    env.pop("DRILLSIM_PURE_PYTHON", None)
    if pure:
        env["DRILLSIM_PURE_PYTHON"] = "1"
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=600, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_compiled_and_pure_python_kernels_agree() -> None:
    compiled = _run(pure=False)
    pure = _run(pure=True)
    assert compiled["numba"] and not pure["numba"]
    assert compiled["trace"][-1][1] > 1e5  # the bit is on bottom with WOB: that branch ran
    a, b = np.array(compiled["trace"]), np.array(pure["trace"])
    scale = np.maximum(np.abs(a).max(axis=0), 1e-30)
    assert np.max(np.abs(a - b) / scale) < 1e-9
    for key in ("ua", "ut", "va", "vt", "sc"):
        x, y = np.array(compiled["state"][key]), np.array(pure["state"][key])
        assert np.allclose(x, y, rtol=1e-9, atol=1e-12), key
    assert compiled["state"]["stick"] == pure["state"]["stick"]
