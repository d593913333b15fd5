"""The fluid's velocity damping (fluid.damping): built only where the scene sets it, exact over a step, and
blind to the forces: water at rest keeps its hydrostatic pressure, a moving fluid's speed decays as exp(-rate t)."""
import math

import numpy as np
import pytest

from sphfsi.core.case import CaseError, load_case
from sphfsi.fluid_service.damping import VelocityDamping
from sphfsi.fluid_service.scene import build_solver
from support.paths import TANK


def test_not_built_unless_the_scene_sets_it():
    case, _ = load_case(TANK, ["numerics.dx=0.05"])
    assert build_solver(case, "tank").damping is None
    case, _ = load_case(TANK, ["numerics.dx=0.05", "fluid.damping=20.0"])
    assert build_solver(case, "tank").damping.rate == 20.0


def test_a_step_keeps_exp_of_minus_rate_dt():
    assert VelocityDamping(20.0).factor(1e-3) == pytest.approx(math.exp(-0.02), rel=1e-15)


@pytest.mark.parametrize("value", ["-1.0", "1e4"])
def test_a_rate_outside_its_range_is_refused(value):
    with pytest.raises(CaseError, match="fluid.damping"):
        load_case(TANK, [f"fluid.damping={value}"])


def test_still_water_keeps_its_pressure_and_a_stirred_one_slows_as_exp_minus_rate_t():
    case, _ = load_case(TANK, ["numerics.dx=0.05"])
    plain = build_solver(case, "tank")
    case, _ = load_case(TANK, ["numerics.dx=0.05", "fluid.damping=50.0"])
    damped = build_solver(case, "tank")
    for s in (plain, damped):
        s.advance_to(0.02)
    # at rest, the damping changes nothing of the pressure the projection finds
    np.testing.assert_allclose(damped.p, plain.p, rtol=1e-6, atol=1e-6 * plain.p.max())
    # a uniform sideways velocity, which the tank's walls stop only where they are: far from them it decays
    for s in (plain, damped):
        s.v[:, 0] += 0.01
    t0 = damped.t
    plain.advance_to(t0 + 0.02)
    damped.advance_to(t0 + 0.02)
    ratio = np.abs(damped.v[:, 0]).mean() / np.abs(plain.v[:, 0]).mean()
    # the walls' projection reshapes both flows alike to first order: within 10 % of exp(-rate t) (measured 6 %)
    assert ratio == pytest.approx(math.exp(-50.0 * (damped.t - t0)), rel=0.10)
