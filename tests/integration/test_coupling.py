"""Coupled fluid-structure scenes in-process: interface bookkeeping, the exchanged loads, and the schemes. The
coarse gate is coupled once per scheme (module fixture) and each test looks at one aspect."""
import numpy as np
import pytest

from sphfsi.app.participants import in_process as build_participants
from sphfsi.core.case import CaseError, load_case
from sphfsi.core.interface import interface_indices, solid_lattice, surface_particles
from sphfsi.coupler.acceleration import make_acceleration
from sphfsi.coupler.coupling import ExplicitStaggered, Implicit, make_scheme
from support.paths import BAFFLE, GATE

COARSE = ["numerics.dx=0.0025"]


def test_interface_is_the_solid_within_kernel_reach_of_its_surface():
    case, _ = load_case(GATE, COARSE + ["solid.dx=0.0005", "solid.blocks.1.max=[0.105, 0.0845]"])
    X = solid_lattice(case)
    idx = interface_indices(case)
    reach = 2 * 1.2 * 0.0025
    surface = X[surface_particles(X, 0.0005)]
    d = np.sqrt(((X[:, None, :] - surface[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
    assert np.array_equal(idx, np.nonzero(d <= reach + 1e-12)[0])
    # the gate is 10 particles thick and the reach 12 spacings: all of it; the same list on both sides
    assert len(idx) == len(X)


# scheme and the fluid's interface condition of each variant
VARIANTS = {"explicit": ("explicit", "dirichlet"), "implicit": ("implicit", "dirichlet"), "robin": ("explicit", "robin")}


def _coupled(variant, windows=5):
    scheme, interface = VARIANTS[variant]
    case, _ = load_case(GATE, COARSE + [f'coupling.scheme="{scheme}"', f'coupling.interface="{interface}"'])
    solid, fluid = build_participants(case, str(GATE))
    solid.initialise()
    fluid.initialise()
    s = make_scheme(case, [solid, fluid])
    totals = []
    t = 0.0
    for _ in range(windows):
        t += 0.001
        s.advance(t)
        loads = fluid.interface_loads()
        on_solid = solid.solver.f_ext[solid.interface]
        totals.append((loads.sum(axis=0), on_solid.sum(axis=0), solid.solver.f_ext.sum(axis=0)))
    return s, solid, fluid, totals


# windows coupled per variant: the explicit scheme is looked at over 2, the implicit one over 6, the explicit one
# with the Robin interface over 30 (0.03 s, where the gate has moved 8.7 mm)
WINDOWS = {"explicit": 2, "implicit": 6, "robin": 30}


@pytest.fixture(scope="module")
def coupled():
    """The coarse gate coupled over its first windows, once per scheme, on first use."""
    done = {}

    def get(scheme):
        if scheme not in done:
            done[scheme] = _coupled(scheme, windows=WINDOWS[scheme])
        return done[scheme]
    return get


@pytest.mark.parametrize("scheme, cls", [("explicit", ExplicitStaggered), ("implicit", Implicit),
                                         ("robin", ExplicitStaggered)])
def test_case_chooses_the_coupling_scheme(coupled, scheme, cls):
    s, _, _, _ = coupled(scheme)
    assert isinstance(s, cls)


@pytest.mark.parametrize("scheme", ["explicit", "implicit", "robin"])
def test_solid_receives_exactly_the_interface_force_of_the_fluid(coupled, scheme):
    _, _, _, totals = coupled(scheme)
    for loads, on_interface, on_solid in totals:
        # the total force on the solid is minus the total interface force on the fluid (the fluid's pressure
        # force on the structure particles), every window, to round-off
        assert np.allclose(on_interface, loads, rtol=1e-12, atol=1e-12)
        assert np.allclose(on_solid, loads, rtol=1e-12, atol=1e-12)


def test_first_explicit_window_sees_the_hydrostatic_push_on_the_gate(coupled):
    _, _, _, totals = coupled("explicit")
    # the first window sees the still water's hydrostatic push on the gate: rho g (H y - y^2/2) over the gate
    rho, g, H, y0, y1 = 1000.0, 9.81, 0.14, 0.001, 0.083
    hydro = rho * g * ((H * y1 - y1 ** 2 / 2) - (H * y0 - y0 ** 2 / 2))
    assert abs(totals[0][0][0] / hydro - 1.0) < 0.1, (totals[0][0], hydro)


def test_robin_interface_makes_one_explicit_pass_follow_the_implicit_coupling(coupled):
    """With the Dirichlet interface the explicit scheme diverges on the gate within three windows
    (test_coupling_failures); with the Robin interface it runs one pass per window and its tip follows the
    implicit scheme's (measured: 8.50 against 8.71 mm at 0.03 s, 2.4 %; the whole 0.15 s within 0.41 mm)."""
    robin, solid, _, totals = coupled("robin")
    implicit, solid_implicit, _, _ = _coupled("implicit", windows=30)
    forces = np.array([loads[0] for loads, _, _ in totals])
    assert robin.iterations == robin.windows >= 30 and np.isfinite(forces).all()
    # no window-to-window alternation: the force along the flow grows smoothly from the first window on
    assert (forces > 0).all() and (np.abs(np.diff(forces)) < 0.5 * forces[1:]).all(), forces
    tip, tip_implicit = solid.probe_values()[0], solid_implicit.probe_values()[0]
    assert tip_implicit > 0.005 and abs(tip / tip_implicit - 1.0) < 0.05, (tip, tip_implicit)


def test_implicit_gate_moves_downstream(coupled):
    _, solid, _, _ = coupled("implicit")
    tip = solid.probe_values()
    assert tip[0] > 0.0           # the free end swings to the right, away from the water


def test_implicit_windows_converge(coupled):
    s, _, _, _ = coupled("implicit")
    assert s.last_residual <= 1e-4 and 1 < s.last_iterations < 30


def test_implicit_scheme_records_every_window_converged(coupled):
    s, _, _, _ = coupled("implicit")
    records = s.records()
    assert len(records) == 6 and all(r["converged"] == 1 for r in records)


class _PrescribedSolid:
    """A solid whose interface moves as x(t) = x0 + A sin(omega t) whatever the loads (a stand-in that makes the
    fixed point of every window known exactly)."""
    kind = "solid"

    def __init__(self):
        self.t, self.A, self.omega, self.x0 = 0.0, np.array([[1e-3, 2e-4], [3e-4, -1e-3]]), 300.0, np.zeros((2, 2))

    def x(self, t):
        return self.x0 + self.A * np.sin(self.omega * t)

    def interface_kinematics(self):
        return self.x(self.t), self.A * self.omega * np.cos(self.omega * self.t)

    def set_interface_loads(self, forces):
        pass

    def advance(self, t):
        self.t = t
        return {"solid": 1}

    def save(self):
        self._saved = self.t

    def restore(self):
        self.t = self._saved


class _RecordingFluid:
    kind = "fluid"

    def __init__(self):
        self.t, self.received = 0.0, []

    def set_interface_kinematics(self, x, v):
        self.received.append((self.t, x.copy(), v.copy()))

    def advance(self, t):
        self.t = t
        return {"fluid": 1}

    def interface_loads(self):
        # some load (the prescribed solid ignores it): a window without any would end after one evaluation
        return np.ones((2, 2))

    def time_step(self):
        return 2e-4

    def save(self):
        self._saved = self.t

    def restore(self):
        self.t = self._saved
        self.received.pop()


@pytest.mark.parametrize("scaling, predictor, reuse", [("none", "velocity", 0), ("window", "velocity", 5),
                                                       ("window", "acceleration", 5)])
def test_implicit_fluid_gets_end_positions_and_the_late_window_velocity(scaling, predictor, reuse):
    """Per window the fluid ends with the solid's end-of-window positions and the solid's mean velocity over the
    window's last half, (x(t1) - x(t1 - dt/2)) / (dt/2), not its instantaneous velocity (coupler/coupling.py),
    whichever scaling of the velocities, first guess and reuse of past windows the iteration takes."""
    solid, fluid = _PrescribedSolid(), _RecordingFluid()
    s = Implicit(solid, fluid, make_acceleration("iqn_ils", initial_omega=0.5, reuse_windows=reuse), tolerance=1e-10,
                 max_iterations=20, scaling=scaling, predictor=predictor)
    dt = 2e-4
    s.advance(5 * dt)
    assert s.windows == 5 and len(fluid.received) == 5
    for k, (t0, x, v) in enumerate(fluid.received):
        t1 = (k + 1) * dt
        assert t0 == pytest.approx(k * dt)
        assert np.allclose(x, solid.x(t1), rtol=0, atol=1e-12)
        late = (solid.x(t1) - solid.x(t1 - dt / 2)) / (dt / 2)
        assert np.allclose(v, late, rtol=0, atol=1e-9)
        assert not np.allclose(v, solid.A * solid.omega * np.cos(solid.omega * t1), rtol=0, atol=1e-6)


def test_second_order_first_guess_is_closer_for_a_smooth_motion():
    """For a smooth interface motion the second-order guess (the change of the late velocity over the last two
    windows too) starts each window nearer its fixed point than the first-order one (first_residual, logged)."""
    first = {}
    for predictor in ("velocity", "acceleration"):
        s = Implicit(_PrescribedSolid(), _RecordingFluid(), make_acceleration("iqn_ils", initial_omega=0.5),
                     tolerance=1e-10, max_iterations=20, predictor=predictor)
        s.advance(20 * 2e-4)
        first[predictor] = np.median([r["first_residual"] for r in s.records()[2:]])
    assert first["acceleration"] < 0.1 * first["velocity"], first


def test_structure_without_interface_is_bad_input():
    case, _ = load_case(GATE, COARSE + ["solid.blocks.0.min=[1.0, 0.001]", "solid.blocks.0.max=[1.005, 0.08]",
                                        "solid.blocks.1.min=[1.0, 0.08]", "solid.blocks.1.max=[1.005, 0.083]",
                                        "probes.tip.position=[1.0025, 0.001]"])
    solid, fluid = build_participants(case, "gate.toml")
    with pytest.raises(CaseError, match="gate.toml: solid.blocks: the structure lies outside the fluid domain"):
        fluid.initialise()


def _repeated_evaluations(interface, count=3):
    """The coarse gate's fluid evaluated `count` times from one saved state with the same end-of-window
    kinematics (the structure pushed into the water at 0.05 m/s), as the implicit scheme repeats a window."""
    case, _ = load_case(GATE, COARSE + ['coupling.scheme="implicit"', f'coupling.interface="{interface}"'])
    solid, fluid = build_participants(case, str(GATE))
    solid.initialise()
    fluid.initialise()
    x, v = solid.interface_kinematics()
    dt = fluid.time_step()
    v = v + np.array([0.05, 0.0])
    fluid.save()
    forces = []
    for _ in range(count):
        fluid.set_interface_kinematics(x + dt * v, v)
        fluid.advance(dt)
        forces.append(fluid.interface_loads().sum(axis=0))
        fluid.restore()
    return np.array(forces)


def test_implicit_robin_rows_take_the_last_evaluations_force_across_restores():
    """Given the same kinematics again, the Dirichlet fluid answers the same force to the bit; the Robin fluid
    takes the force of its last evaluation as the one those kinematics answer (restore() does not take it back),
    so its answers walk towards the Dirichlet force, the fixed point they share (measured -10.3, -19.6, -28.6 N/m
    against -296.8: the structure's own mass is small beside the water's)."""
    dirichlet = _repeated_evaluations("dirichlet")
    assert (dirichlet == dirichlet[0]).all()
    robin = _repeated_evaluations("robin")[:, 0]
    target = dirichlet[0, 0]
    assert target < 0 and (np.diff(np.abs(robin - target)) < 0).all() and (robin > target).all(), (robin, target)


def test_implicit_windows_without_a_load_across_the_interface_take_one_pass():
    """The coarse baffle before the water reaches it: the fluid exerts no force, so the solid's answer does not
    depend on the guess and one evaluation is the window's answer, although the relative residual of the
    baffle's small free motion is above the tolerance (the guess carries it on at its last velocity)."""
    case, _ = load_case(BAFFLE, ["numerics.dx=0.0073", 'coupling.scheme="implicit"', 'coupling.interface="dirichlet"',
                                 'coupling.predictor="velocity"'])
    solid, fluid = build_participants(case, str(BAFFLE))
    solid.initialise()
    fluid.initialise()
    s = make_scheme(case, [solid, fluid])
    s.advance(0.004)
    records = s.records()
    assert len(records) >= 3 and all(r["iterations"] == 1 and r["converged"] == 1 for r in records)
    assert all(r["force_x"] == 0.0 and r["force_y"] == 0.0 for r in records)
    assert max(r["residual"] for r in records) > s.tolerance, records
