"""T_d and τ while sliding (drillsim.analysis.slide_test): the physics a slide-drilling tool-face
controller faces. While the string slides axially, torsional friction acts as a viscous
torque μF_N r²/u̇ per contact, so T_d and τ must grow with the friction factor."""

from __future__ import annotations

import math

import pytest

from drillsim.analysis.slide_test import slide_step_test
from drillsim.case import load_case
from drillsim.errors import DrillsimError


@pytest.fixture(scope="module")
def friction_pair():
    base = load_case("well_lateral")
    return [slide_step_test(base.with_overrides({"friction.open_hole": mu}), dt=0.005,
                            settle_s=150.0, observe_s=600.0) for mu in (0.2, 0.4)]


def test_sliding_tau_and_dead_time_grow_with_open_hole_friction(friction_pair):
    lo, hi = friction_pair
    assert lo.identification.moved and hi.identification.moved
    assert hi.time_constant_s > 1.5 * lo.time_constant_s
    assert hi.dead_time_s > lo.dead_time_s
    assert hi.viscous_time_constant_s > 1.5 * lo.viscous_time_constant_s
    # sliding, not rotating: the bit is on bottom drilling at the set ROP
    for r in friction_pair:
        assert r.rop_ft_per_h == pytest.approx(60.0, rel=0.02)
        assert r.wob_lbf > 500.0


def test_the_move_alone_ends_in_the_string_turned_as_a_whole(friction_pair):
    """Nothing holds the string torsionally to the hole but friction that acts on its speed,
    so a move of the top drive ends with the whole string, bit included, turned by it: K = 1,
    short of it only by the FOPDT's own tail e^(-(t_obs - T_d)/τ). The reactive-torque walk
    still going on at the move (a few to tens of degrees here) is removed by the reference
    run; read off the run with the move alone, K would be short by that walk."""
    for r in friction_pair:
        assert r.valid, r.invalid_reason
        assert r.walk_after_move_deg < -5.0  # there is a walk to remove
        tail = math.exp(-(600.0 - r.dead_time_s) / r.time_constant_s)
        assert 1.0 - 2.0 * tail - 0.005 <= r.plant_gain <= 1.005
        assert abs(r.identification.initial) < 1e-9  # the runs coincide before the move


def test_sliding_time_constant_is_far_longer_than_off_bottom(friction_pair):
    """Off bottom the housing follows a move within seconds (mostly dead time); sliding, the
    viscous torsional friction makes τ tens of seconds on the same string."""
    assert friction_pair[0].time_constant_s > 20.0


def test_slide_test_needs_a_running_motor():
    case = load_case("well_lateral")
    with pytest.raises(DrillsimError, match="flow"):
        slide_step_test(case, flow_gpm=0.0)
    with pytest.raises(DrillsimError, match="must be > 0"):
        slide_step_test(case, move_deg=-5.0)
