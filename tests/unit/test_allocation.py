"""core/allocation.py: glibc's thresholds raised once, where glibc is the allocator; nothing done elsewhere."""
import platform
import sys

from sphfsi.core import allocation


def test_the_thresholds_are_set_once_where_glibc_allocates():
    glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    first = allocation.keep_freed_memory()
    assert first is glibc
    assert allocation.keep_freed_memory() is first     # the second call changes nothing and says the same


def test_building_a_fluid_sets_them():
    from support.paths import CASES
    from sphfsi.core.case import load_case
    from sphfsi.fluid_service.scene import build_solver
    allocation._done = None                            # as in a fresh process
    case, _ = load_case(CASES / "hydrostatic_tank.toml", ["numerics.dx=0.05"])
    build_solver(case, "test")
    assert allocation._done is not None
