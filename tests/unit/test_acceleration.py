"""Fixed-point accelerations of the implicit coupling (sphfsi.coupler.acceleration), driven by the window loop the
coupled runs use (sphfsi.coupler.iteration), on model problems whose fixed point is known: linear contractions and
divergent maps (the added-mass case of plain iteration), a mildly nonlinear map, window-to-window reuse of
IQN-ILS columns, and the parameter and input checks."""
import numpy as np
import pytest

from sphfsi.coupler.acceleration import IQNILS, Aitken, ConstantRelaxation, make_acceleration
from sphfsi.coupler.iteration import displacement_residual, iterate_window

N = 10
TOL = 1e-10
MAX_IT = 500


def symmetric_map(lo, hi, seed=7):
    """H(x) = A x + b with A random symmetric (fixed seed), eigenvalues in [lo, hi] with both ends present.
    A spectrum of both signs is what defeats a single relaxation factor: the best constant omega is
    2 / (2 - lo - hi), its rate 1 - omega (1 - hi)."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((N, N)))
    lam = np.concatenate([[lo, hi], rng.uniform(lo, hi, N - 2)])
    a = q @ np.diag(lam) @ q.T
    b = rng.standard_normal(N)
    return a, b, np.linalg.solve(np.eye(N) - a, b)


def residual(x, x_tilde):
    """The coupling's residual with the reference configuration at 0."""
    return displacement_residual(x, x_tilde, np.zeros_like(x))


def window(h, x0, acc, tol=TOL, max_it=MAX_IT):
    return iterate_window(h, x0, acc, residual, tol, max_it)


def run(acc, a, b, x0=None, tol=TOL, max_it=MAX_IT):
    return window(lambda x: a @ x + b, np.zeros(N) if x0 is None else x0, acc, tol, max_it)


def rel_error(x, ref):
    return np.linalg.norm(x - ref) / np.linalg.norm(ref)


def test_linear_contraction():
    a, b, x_star = symmetric_map(-0.9, 0.5)   # spectral radius 0.9: plain iteration converges, slowly
    const = run(ConstantRelaxation(1.0), a, b)
    aitken = run(Aitken(0.5), a, b)
    iqn = run(IQNILS(0.5), a, b)
    # measured: constant 216, Aitken 38, IQN-ILS 12 (seed 7)
    assert const.converged and const.iterations > 150
    assert aitken.converged and aitken.iterations < const.iterations / 3
    assert iqn.converged and iqn.iterations <= N + 2
    assert iqn.iterations < aitken.iterations / 2
    for res in (const, aitken, iqn):
        assert rel_error(res.answer, x_star) < 1e-9   # ||x - x*|| <= ||r|| / (1 - rho): 10 x the tolerance


def test_divergent_map():
    a, b, x_star = symmetric_map(-1.5, 0.5)   # spectral radius 1.5: plain iteration diverges
    plain = run(ConstantRelaxation(1.0), a, b, max_it=60)
    assert not plain.converged and np.linalg.norm(plain.answer) > 1e6 * np.linalg.norm(x_star)
    aitken = run(Aitken(0.5), a, b)
    iqn = run(IQNILS(0.5), a, b)
    # measured: Aitken 44, IQN-ILS 12
    assert aitken.converged and rel_error(aitken.answer, x_star) < 1e-9
    assert iqn.converged and iqn.iterations <= N + 2 and rel_error(iqn.answer, x_star) < 1e-9


def test_nonlinear_map_same_fixed_point():
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.standard_normal((N, N)))
    s = q @ np.diag(np.concatenate([[-1.0, 0.5], rng.uniform(-1.0, 0.5, N - 2)])) @ q.T
    c = rng.standard_normal(N)

    def h(x):   # Lipschitz 0.8: a unique fixed point
        return 0.8 * np.tanh(s @ x) + c

    ref = window(h, np.zeros(N), ConstantRelaxation(0.7), 1e-14, 2000)
    assert ref.converged
    counts = {}
    for acc in (ConstantRelaxation(1.0), Aitken(0.5), IQNILS(0.5)):
        res = window(h, np.zeros(N), acc)
        assert res.converged, acc.name
        assert rel_error(res.answer, ref.answer) < 1e-9, acc.name
        counts[acc.name] = res.iterations
    # measured: constant 44, Aitken 20, IQN-ILS 14
    assert counts["iqn_ils"] < counts["aitken"] < counts["constant"]


def test_iqn_reuse_of_past_windows():
    a, b1, x1 = symmetric_map(-1.5, 0.5)
    b2 = b1 + 0.3 * np.random.default_rng(1).standard_normal(N)   # next window: new loads, same Jacobian
    x2 = np.linalg.solve(np.eye(N) - a, b2)
    counts = {}
    for reuse in (0, 1):
        acc = IQNILS(0.5, reuse_windows=reuse)
        first = run(acc, a, b1)
        second = run(acc, a, b2, x0=first.answer)
        assert first.converged and second.converged
        assert rel_error(second.answer, x2) < 1e-9
        counts[reuse] = [first.iterations, second.iterations]
    # measured: [12, 12] without reuse, [12, 2] with the first window's columns
    assert counts[0][1] >= N
    assert counts[1][1] <= 3


def test_iqn_reuse_window_count():
    a, b, _ = symmetric_map(-0.9, 0.5)
    acc = IQNILS(0.5, reuse_windows=0)
    run(acc, a, b)
    assert acc.columns > 0
    acc.start_window()
    assert acc.columns == 0            # reuse_windows = 0: each window starts from scratch
    acc = IQNILS(0.5, reuse_windows=2)
    for k in range(4):                 # windows add columns beyond n: only the newest n are kept
        run(acc, a, b + k)
        assert 0 < acc.columns <= N


def test_iqn_filter_drops_dependent_columns():
    a = np.array([[0.2, 0.1, 0.0], [0.1, -0.5, 0.3], [0.0, 0.3, 0.4]])
    b = np.array([1.0, -2.0, 0.5])
    acc = IQNILS(0.5)
    acc.start_window()
    e = np.array([1.0, 0.0, 0.0])
    # steps along one direction only: the second residual difference equals the first
    for x in (np.zeros(3), e, 2.0 * e):
        x_next = acc.update(x, a @ x + b)
    assert acc.filtered == 1 and acc.columns == 1
    assert np.all(np.isfinite(x_next))


def test_first_iteration_is_relaxation_and_aitken_restarts():
    x = np.array([1.0, -2.0, 3.0])
    x_tilde = np.array([2.0, 0.0, 2.0])
    for acc in (ConstantRelaxation(0.25), Aitken(0.25), IQNILS(0.25)):
        acc.start_window()
        np.testing.assert_allclose(acc.update(x, x_tilde), x + 0.25 * (x_tilde - x), rtol=0, atol=1e-15)
    a, b, _ = symmetric_map(-1.5, 0.5)
    aitken = Aitken(0.25)
    run(aitken, a, b)
    assert aitken.omega != 0.25
    aitken.start_window()
    assert aitken.omega == 0.25


def test_aitken_zero_denominator_keeps_omega():
    acc = Aitken(0.4)
    acc.start_window()
    r = np.array([1.0, 2.0])
    acc.update(np.zeros(2), r)
    x = np.array([5.0, -1.0])
    np.testing.assert_allclose(acc.update(x, x + r), x + 0.4 * r)   # r_k = r_{k-1}: 0/0 avoided
    assert acc.omega == 0.4


def test_aitken_omega_clipped():
    acc = Aitken(0.5, max_omega=0.8)
    acc.start_window()
    acc.update(np.zeros(1), np.array([1.0]))
    acc.update(np.array([0.5]), np.array([0.5 + 0.99]))   # residual barely shrinks: secant omega = 50
    assert acc.omega == 0.8


@pytest.mark.parametrize("acc", [ConstantRelaxation(0.5), Aitken(0.5), IQNILS(0.5)], ids=lambda a: a.name)
def test_update_leaves_inputs_alone(acc):
    a, b, _ = symmetric_map(-0.9, 0.5)
    acc.start_window()
    x = np.linspace(0.0, 1.0, N)
    for _ in range(4):   # with history, so IQN-ILS takes its least-squares branch
        x_tilde = a @ x + b
        x_copy, xt_copy = x.copy(), x_tilde.copy()
        x_next = acc.update(x, x_tilde)
        np.testing.assert_array_equal(x, x_copy)
        np.testing.assert_array_equal(x_tilde, xt_copy)
        assert not np.shares_memory(x_next, x) and not np.shares_memory(x_next, x_tilde)
        x_tilde[:] = 1e9   # the caller reusing its buffer must not corrupt the history
        x = x_next
    x_tilde = a @ x + b
    assert np.all(np.isfinite(acc.update(x, x_tilde)))


@pytest.mark.parametrize("omega", [0.0, 1.5, -0.2])
@pytest.mark.parametrize("cls", [ConstantRelaxation, Aitken, IQNILS], ids=lambda c: c.__name__)
def test_relaxation_factor_outside_0_1_is_refused_naming_it(cls, omega):
    with pytest.raises(ValueError, match=str(omega)):
        cls(omega)


@pytest.mark.parametrize("make, named", [
    (lambda: Aitken(0.5, max_omega=0.3), "0.3"),
    (lambda: IQNILS(0.5, reuse_windows=-1), "-1"),
    (lambda: make_acceleration("newton", omega=0.5), "'newton'"),
    (lambda: make_acceleration("aitken", omega=1.5), "1.5"),
    (lambda: make_acceleration("constant", omega=0.5, reuse_windows=2), "reuse_windows"),
], ids=["aitken max_omega below omega", "negative reuse_windows", "unknown acceleration",
        "factory omega above 1", "reuse_windows without IQN-ILS"])
def test_bad_parameter_is_refused_naming_it(make, named):
    with pytest.raises(ValueError, match=named):
        make()


def test_update_of_mismatched_shapes_is_refused():
    with pytest.raises(ValueError, match="shapes"):
        ConstantRelaxation(0.5).update(np.zeros(3), np.zeros(4))


def test_update_of_a_non_finite_answer_is_refused():
    with pytest.raises(ValueError, match="non-finite"):
        Aitken(0.5).update(np.zeros(2), np.array([1.0, np.nan]))


def test_factory():
    assert isinstance(make_acceleration("constant", omega=0.3), ConstantRelaxation)
    aitken = make_acceleration("aitken", omega=0.3, max_omega=0.9)
    assert isinstance(aitken, Aitken) and aitken.initial_omega == 0.3 and aitken.max_omega == 0.9
    iqn = make_acceleration("iqn_ils", initial_omega=0.2, reuse_windows=3)
    assert isinstance(iqn, IQNILS) and iqn.reuse_windows == 3 and iqn.name == "iqn_ils"


def test_residual_is_relative_to_the_displacement_from_the_reference():
    x_ref = np.array([10.0, 10.0])
    x_tilde = x_ref + np.array([3.0, 4.0])             # displaced by 5
    assert displacement_residual(x_tilde - np.array([0.05, 0.0]), x_tilde, x_ref) == pytest.approx(0.01)


def test_residual_of_a_structure_at_rest_is_measured_against_a_floor():
    # displacement round-off: the floor 1e-12 sqrt(n) keeps the ratio finite, and such an answer converges
    x_ref = np.array([1.0, 2.0])
    noise = np.array([1e-16, -2e-16])
    assert displacement_residual(x_ref, x_ref + noise, x_ref) < 1e-3
    assert displacement_residual(x_ref, x_ref, x_ref) == 0.0


def test_window_stops_at_max_iterations_unconverged():
    a, b, _ = symmetric_map(-1.5, 0.5)
    res = run(ConstantRelaxation(1.0), a, b, max_it=7)
    assert res.iterations == 7 and not res.converged and res.residual > TOL


def test_window_restarts_the_participants_between_evaluations_only():
    a, b, _ = symmetric_map(-0.9, 0.5)
    calls = []
    res = iterate_window(lambda x: calls.append("evaluate") or a @ x + b, np.zeros(N), IQNILS(0.5), residual, TOL,
                         MAX_IT, retry=lambda: calls.append("retry"))
    assert calls == ["evaluate", "retry"] * (res.iterations - 1) + ["evaluate"]


def test_a_window_whose_answer_cannot_depend_on_the_guess_ends_after_one_evaluation():
    # H(x) = b whatever x (nothing crosses the interface): the first answer is the fixed point, although the
    # residual against the guess is large
    _, b, _ = symmetric_map(-0.9, 0.5)
    calls = []
    res = iterate_window(lambda x: calls.append("evaluate") or b.copy(), np.zeros(N), IQNILS(0.5), residual, TOL,
                         MAX_IT, independent=lambda: True)
    assert calls == ["evaluate"] and res.iterations == 1 and res.converged and res.residual > TOL
    assert np.array_equal(res.answer, b)
    dependent = iterate_window(lambda x: b.copy(), np.zeros(N), IQNILS(0.5), residual, TOL, MAX_IT)
    assert dependent.iterations > 1 and dependent.converged
