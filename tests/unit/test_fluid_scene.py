"""The fluid scene (sphfsi.fluid_service.scene.build_parts) builds only the shifting and turbulence model the case
declares."""
from sphfsi.core.case import load_case
from sphfsi.fluid_service.scene import build_parts
from sphfsi.fluid_service.shifting import FreeSurfaceShifting, PerTime, StandardShifting
from sphfsi.fluid_service.turbulence import SPSTurbulence
from support.paths import DAM


def test_dam_break_gets_free_surface_shifting_per_time_and_no_turbulence_model():
    case, _ = load_case(DAM, [])
    shifting, turbulence = build_parts(case, speed=2.4)
    assert isinstance(shifting, PerTime) and isinstance(shifting.base, FreeSurfaceShifting) and turbulence is None
    assert shifting.speed == 2.4
    per_step, _ = build_parts(load_case(DAM, ['fluid.shifting_per="step"'])[0])
    assert type(per_step) is FreeSurfaceShifting


def test_no_shifting_and_sps_turbulence_when_declared():
    case, _ = load_case(DAM, ['fluid.shifting="none"', 'fluid.turbulence={model = "sps", coefficient = 0.15}'])
    shifting, turbulence = build_parts(case)
    assert shifting is None and isinstance(turbulence, SPSTurbulence) and turbulence.coefficient == 0.15


def test_standard_shifting_when_declared():
    case, _ = load_case(DAM, ['fluid.shifting="standard"', 'fluid.shifting_per="step"'])
    shifting, _ = build_parts(case)
    assert type(shifting) is StandardShifting
