"""Pressure Poisson equation: Eq. 12 operator on a lattice, a manufactured Poisson problem, agreement of the
solvers, detection of singular systems."""
import numpy as np
import pytest
import scipy.sparse as sp

from sphfsi.fluid_service.operators import laplacian
from sphfsi.fluid_service.ppe import (PPEError, PressureSolver, build_matrix, csr_from_triplets, grouped_rows,
                                      laplacian_rows, matrix_triplets, stacked_csr, unanchored_rows)
from sphfsi.core.geometry import inside_box, lattice_block
from sphfsi.core.kernel import pair_gradients
from sphfsi.core.neighbours import neighbour_lists

ALL_SOLVERS = [{"method": "direct"}, {"method": "ilu_bicgstab"}, {"method": "ilu_gmres"},
               {"method": "amg"}, {"method": "amg", "amg_kind": "sa"}]


def one_set(pos, vol, h, alpha=None):
    off, nb = neighbour_lists(pos, 2 * h)
    return build_matrix([(0, 0, off, nb, pair_gradients(pos, pos, off, nb, h))], [pos], [vol], h, alpha)


def padded_unit_square(n, pad=3):
    """Lattice over the unit square plus `pad` spacings around it, and the mask of the particles inside."""
    dx = 1.0 / n
    w = pad * dx
    pos = lattice_block((-w, -w), (1 + w, 1 + w), dx)
    return dx, pos, inside_box(pos, (0.0, 0.0), (1.0, 1.0))


def test_laplacian_of_quadratic_is_four_inside_a_lattice():
    dx = 0.05
    h = 1.2 * dx
    pos = lattice_block((0.0, 0.0), (1.0, 1.0), dx)
    A = one_set(pos, np.full(len(pos), dx * dx), h)
    interior = inside_box(pos, (3 * dx, 3 * dx), (1 - 3 * dx, 1 - 3 * dx))  # full kernel support
    lap = -(A @ (pos ** 2).sum(1))  # A is -lap
    # Exact for quadratics up to one lattice factor: the regulariser eta = 0.1 h and the lattice sum at
    # h = 1.2 dx give 3.9227 instead of 4 (-1.9 %), the same at every interior particle and every dx.
    assert np.ptp(lap[interior]) < 1e-9
    assert abs(lap[interior].mean() - 4.0) < 0.1, lap[interior].mean()
    assert np.abs(A @ (3 * pos[:, 0] - 2 * pos[:, 1] + 1))[interior].max() < 1e-9  # linear fields: zero
    d = A.diagonal()
    off = A - sp.diags(d)
    assert (d > 0).all() and off.data.max() <= 0.0  # M-matrix signs
    assert np.abs(A @ np.ones(len(pos))).max() < 1e-9 * d.max()  # zero row sums without a Dirichlet row


def manufactured_error(n):
    """-lap P = 2 pi^2 sin(pi x) sin(pi y) on the unit square, P = 0 on the rows outside it (alpha = 0)."""
    dx, pos, inside = padded_unit_square(n)
    h = 1.2 * dx
    A = one_set(pos, np.full(len(pos), dx * dx), h, alpha=inside.astype(float))
    exact = np.sin(np.pi * pos[:, 0]) * np.sin(np.pi * pos[:, 1])
    b = np.where(inside, 2 * np.pi ** 2 * exact, 0.0)
    p, info = PressureSolver("direct").solve(A, b)
    assert info["residual"] <= 1e-8
    assert np.all(p[~inside] == 0.0)
    return np.abs(p - exact)[inside].max()


def test_manufactured_poisson_solution_converges():
    e20, e40 = manufactured_error(20), manufactured_error(40)
    # measured: max error 0.091 at dx = 1/20 and 0.054 at 1/40 (of a peak of 1). It is led by the P = 0 band,
    # which sits up to 3 spacings outside the square where the exact solution is not 0, and falls about like dx
    # towards the 2 % floor of the lattice factor above.
    assert e20 < 0.12 and e40 < 0.07, (e20, e40)
    assert e40 < 0.7 * e20, (e20, e40)


def test_blocks_of_several_sets_give_the_one_set_matrix():
    dx, pos, inside = padded_unit_square(10)
    h = 1.2 * dx
    vol = np.full(len(pos), dx * dx)
    alpha = np.where(inside, 1.0, 0.3)
    sets = [pos[inside], pos[~inside]]
    vols = [vol[inside], vol[~inside]]
    blocks = []
    for q in (0, 1):
        for s in (0, 1):
            off, nb = neighbour_lists(sets[q], 2 * h, None if q == s else sets[s])
            blocks.append((q, s, off, nb, pair_gradients(sets[q], sets[s], off, nb, h)))
    order = np.concatenate([np.nonzero(inside)[0], np.nonzero(~inside)[0]])
    split = build_matrix(blocks, sets, vols, h, alpha[order])
    whole = one_set(pos, vol, h, alpha)[order][:, order]
    assert abs(split - whole).max() < 1e-12 * abs(whole).max()
    # unweighted, the matrix is minus the fluid's explicit Eq. 12 operator summed over the same blocks
    f = np.sin(3 * pos[order, 0]) + pos[order, 1] ** 3
    fs = [f[:len(sets[0])], f[len(sets[0]):]]
    lap = [np.zeros(len(sets[0])), np.zeros(len(sets[1]))]
    for q, s, off, nb, g in blocks:
        laplacian(sets[q], fs[q], sets[s], fs[s], vols[s], off, nb, g, h, lap[q])
    plain = build_matrix(blocks, sets, vols, h)
    assert np.abs(plain @ f + np.concatenate(lap)).max() < 1e-10 * np.abs(plain @ f).max()


def nonsymmetric_problem(seed=0):
    """A jittered block with uneven volumes and a free-surface ramp of alpha on top: non-symmetric rows."""
    rng = np.random.default_rng(seed)
    dx = 1.0 / 30
    h = 1.2 * dx
    pos = lattice_block((0.0, 0.0), (1.0, 1.0), dx) + 0.1 * dx * rng.uniform(-1, 1, (900, 2))
    vol = dx * dx * rng.uniform(0.8, 1.2, len(pos))
    y = pos[:, 1]
    alpha = np.clip((1.0 - y) / (3 * dx) - 0.5, 0.0, 1.0)  # 0 on the top row, a ramp below, 1 deeper
    A = one_set(pos, vol, h, alpha)
    b = alpha * (1.0 + rng.standard_normal(len(pos)))
    return A, b


def test_all_solvers_agree_and_meet_rtol():
    A, b = nonsymmetric_problem()
    assert abs(A - A.T).max() > 1e-3 * abs(A).max()
    solutions = []
    for kw in ALL_SOLVERS:
        p, info = PressureSolver(rtol=1e-8, **kw).solve(A, b)
        assert info["method"] == kw["method"]
        assert info["residual"] <= 1e-8, info
        assert np.linalg.norm(A @ p - b) / np.linalg.norm(b) == pytest.approx(info["residual"], rel=1e-6, abs=1e-15)
        assert isinstance(info["iterations"], int) and info["iterations"] >= 1
        solutions.append(p)
    for p in solutions[1:]:
        assert np.linalg.norm(p - solutions[0]) <= 1e-6 * np.linalg.norm(solutions[0])


def test_initial_guess_that_is_the_solution_takes_at_most_one_iteration():
    A, b = nonsymmetric_problem(1)
    solver = PressureSolver("ilu_bicgstab")
    p, info = solver.solve(A, b)
    p2, info2 = solver.solve(A, b, x0=p)
    assert info2["iterations"] <= 1 and info2["residual"] <= solver.rtol


def test_zero_right_hand_side_gives_zero_pressure():
    A, b = nonsymmetric_problem(1)
    p0, info0 = PressureSolver("ilu_bicgstab").solve(A, np.zeros_like(b))
    assert not p0.any() and info0["residual"] == 0.0


def all_neumann():
    dx = 0.1
    pos = lattice_block((0.0, 0.0), (1.0, 1.0), dx)
    A = one_set(pos, np.full(len(pos), dx * dx), 1.2 * dx)  # alpha = 1 everywhere: no Dirichlet row
    b = np.ones(len(pos))  # not orthogonal to the constants: no solution at all
    return A, b


@pytest.mark.parametrize("method", PressureSolver.METHODS)
def test_singular_system_is_detected(method):
    A, b = all_neumann()
    with pytest.raises(PPEError, match="singular.*no Dirichlet"):
        PressureSolver(method).solve(A, b)


@pytest.mark.parametrize("method", ["ilu_bicgstab", "ilu_gmres", "amg", "direct"])
def test_unchecked_inconsistent_system_fails_with_method_iterations_and_residual(method):
    A, b = all_neumann()
    with pytest.raises(PPEError, match=rf"{method}") as e:
        PressureSolver(method, check=False, max_iterations=40).solve(A, b)
    msg = str(e.value)
    assert "residual" in msg and "iterations" in msg, msg


def test_unknown_solver_is_refused():
    with pytest.raises(ValueError, match="unknown PPE solver"):
        PressureSolver("cg")


def test_right_hand_side_of_the_wrong_length_is_refused():
    A, b = nonsymmetric_problem()
    with pytest.raises(ValueError, match="right-hand side"):
        PressureSolver().solve(A, b[:-1])


def _drifting(steps, n_side=30, seed=3):
    """A PPE matrix per step of a lattice whose particles drift a little each step (as between fluid steps)."""
    rng = np.random.default_rng(seed)
    dx = 1.0 / n_side
    h = 1.2 * dx
    pos = lattice_block((0.0, 0.0), (1.0, 1.0), dx)
    vol = np.full(len(pos), dx * dx)
    alpha = np.clip((1.0 - pos[:, 1]) / (3 * dx) - 0.5, 0.0, 1.0)
    b = alpha * (1.0 + rng.standard_normal(len(pos)))
    out = []
    for _ in range(steps):
        pos = pos + 0.02 * dx * rng.uniform(-1, 1, pos.shape)
        out.append((one_set(pos, vol, h, alpha), b))
    return out


def test_a_kept_amg_hierarchy_serves_amg_reuse_solves_then_is_rebuilt():
    solver = PressureSolver("amg", amg_reuse=3)
    uses = []
    for A, b in _drifting(7):
        _, info = solver.solve(A, b)
        assert info["residual"] <= solver.rtol
        uses.append(solver.get_state()["uses"])
    assert uses == [1, 2, 3, 1, 2, 3, 1]


def test_a_kept_hierarchy_needs_about_the_iterations_of_a_fresh_one():
    fresh, kept = PressureSolver("amg"), PressureSolver("amg", amg_reuse=20)
    n_fresh = [fresh.solve(A, b)[1]["iterations"] for A, b in _drifting(10)]
    n_kept = [kept.solve(A, b)[1]["iterations"] for A, b in _drifting(10)]
    assert sum(n_kept) <= sum(n_fresh) + 10, (n_fresh, n_kept)


def test_a_matrix_of_another_size_gets_a_new_hierarchy():
    solver = PressureSolver("amg", amg_reuse=10)
    (A, b), = _drifting(1)
    solver.solve(A, b)
    (A2, b2), = _drifting(1, n_side=25)
    solver.solve(A2, b2)
    assert solver.get_state()["uses"] == 1 and solver.get_state()["shape"] == list(A2.shape)


def test_a_solver_given_the_kept_state_solves_to_the_same_bits():
    """A run resumed from a checkpoint rebuilds the kept hierarchy from its matrix: the same solutions follow."""
    problems = _drifting(6)
    first = PressureSolver("amg", amg_reuse=4)
    for A, b in problems[:2]:
        first.solve(A, b)
    resumed = PressureSolver("amg", amg_reuse=4)
    resumed.set_state(first.get_state())
    for A, b in problems[2:]:
        p1, _ = first.solve(A, b)
        p2, _ = resumed.solve(A, b)
        assert np.array_equal(p1, p2)


@pytest.mark.parametrize("bad", [{"shape": [3, 3]}, {"data": [1.0], "indices": [0.5], "indptr": [0, 1],
                                                     "shape": [1, 1], "uses": 1, "fresh": 1, "stale": False},
                                 {"data": [1.0], "indices": [5], "indptr": [0, 1], "shape": [1, 1], "uses": 1,
                                  "fresh": 1, "stale": False}])
def test_a_kept_state_that_is_no_matrix_is_refused(bad):
    with pytest.raises(ValueError, match="PPE state"):
        PressureSolver("amg").set_state(bad)


def test_a_system_the_caller_anchored_skips_the_group_search_but_not_the_diagonal():
    import scipy.sparse as sp
    from sphfsi.fluid_service.ppe import PPEError, PressureSolver
    floating = sp.csr_matrix(np.array([[1.0, -1.0], [-1.0, 1.0]]))   # pure Neumann: singular
    with pytest.raises(PPEError, match="singular"):
        PressureSolver("direct").solve(floating, np.array([1.0, -1.0]))
    bad_diagonal = sp.csr_matrix(np.array([[0.0, 0.0], [0.0, 1.0]]))
    with pytest.raises(PPEError, match="non-positive diagonal"):
        PressureSolver("direct").solve(bad_diagonal, np.array([1.0, 1.0]), anchored=True)
    p, _ = PressureSolver("direct").solve(sp.identity(2, format="csr"), np.array([1.0, 2.0]), anchored=True)
    assert p.tolist() == [1.0, 2.0]


# ---- the compiled BiCGSTAB + V-cycle (fluid_service/multigrid.py) against pyamg's cycle and scipy's recursion
def _rs_hierarchy(A):
    import pyamg
    from sphfsi.fluid_service.ppe import RS_POSTSMOOTHER, RS_PRESMOOTHER
    return pyamg.ruge_stuben_solver(A, max_coarse=500, coarse_solver="splu", presmoother=RS_PRESMOOTHER,
                                    postsmoother=RS_POSTSMOOTHER)


def _larger_nonsymmetric(n_side=60, seed=4):
    rng = np.random.default_rng(seed)
    dx = 1.0 / n_side
    pos = lattice_block((0.0, 0.0), (1.0, 1.0), dx) + 0.1 * dx * rng.uniform(-1, 1, (n_side * n_side, 2))
    vol = dx * dx * rng.uniform(0.8, 1.2, len(pos))
    alpha = np.clip((1.0 - pos[:, 1]) / (3 * dx) - 0.5, 0.0, 1.0)
    return one_set(pos, vol, 1.2 * dx, alpha), alpha * (1.0 + rng.standard_normal(len(pos)))


def test_the_compiled_v_cycle_is_pyamgs_to_round_off():
    from sphfsi.fluid_service import multigrid
    A, b = _larger_nonsymmetric()
    ml = _rs_hierarchy(A)
    assert len(ml.levels) >= 3   # a real descent, not only the coarse solve
    z_pyamg = ml.aspreconditioner(cycle="V") @ b
    z = multigrid.vcycle(A, b, multigrid.FlatHierarchy.from_pyamg(ml))
    assert np.abs(z - z_pyamg).max() <= 1e-12 * np.abs(z_pyamg).max()


def test_the_compiled_bicgstab_takes_scipys_iterations_to_the_same_solution():
    import scipy.sparse.linalg as spla
    from sphfsi.fluid_service import multigrid
    A, b = _larger_nonsymmetric(seed=5)
    ml = _rs_hierarchy(A)
    count = [0]
    x_scipy, code = spla.bicgstab(A, b, rtol=1e-10, atol=0.0, maxiter=100, M=ml.aspreconditioner(cycle="V"),
                                  callback=lambda _: count.__setitem__(0, count[0] + 1))
    assert code == 0
    x, iterations, code = multigrid.amg_bicgstab(A, b, np.zeros_like(b), 1e-10 * np.linalg.norm(b), 100,
                                                 multigrid.FlatHierarchy.from_pyamg(ml))
    assert code == multigrid.CONVERGED
    assert iterations == count[0] and iterations >= 3
    assert np.linalg.norm(x - x_scipy) <= 1e-9 * np.linalg.norm(x_scipy)
    # out of iterations: said so, not taken for converged
    _, iterations, code = multigrid.amg_bicgstab(A, b, np.zeros_like(b), 1e-14 * np.linalg.norm(b), 2,
                                                 multigrid.FlatHierarchy.from_pyamg(ml))
    assert (iterations, code) == (2, multigrid.NOT_CONVERGED)


def test_the_first_sweep_from_zero_on_sorted_rows_is_the_full_sweeps_to_the_bit():
    from sphfsi.fluid_service import multigrid
    A, b = _larger_nonsymmetric(seed=9)
    A = A.tocsr()
    A.sort_indices()
    data, indices, indptr = A.data, A.indices.astype(np.int64), A.indptr.astype(np.int64)
    full, short = np.zeros(len(b)), np.full(len(b), np.nan)   # the short sweep zeroes x itself
    multigrid._gauss_seidel(data, indices, indptr, full, b, True)
    lower, split = np.empty(len(b)), np.empty(len(b), dtype=np.int64)
    multigrid._forward_from_zero(data, indices, indptr, short, b, lower, split)
    assert np.array_equal(full, short) and np.abs(full).max() > 0
    # and the residual that goes on from the sweep's sums below the diagonal is the full product's
    r_full, r_short = np.empty(len(b)), np.empty(len(b))
    multigrid._residual(data, indices, indptr, full, b, r_full)
    multigrid._residual_from_lower(data, indices, indptr, short, b, lower, split, r_short)
    assert np.array_equal(r_full, r_short) and np.abs(r_full).max() > 0


def test_a_system_of_one_level_is_solved_by_its_coarse_inverse():
    from sphfsi.fluid_service import multigrid
    A, b = nonsymmetric_problem(2)   # 900 rows: pyamg coarsens once or not at all; cut it to one level
    small = A[:400, :400].tocsr() + sp.identity(400, format="csr")
    ml = _rs_hierarchy(small)
    assert len(ml.levels) == 1
    z = multigrid.vcycle(small, b[:400], multigrid.FlatHierarchy.from_pyamg(ml))
    assert np.linalg.norm(small @ z - b[:400]) <= 1e-10 * np.linalg.norm(b[:400])


def test_an_empty_row_and_column_of_the_coarsest_level_is_left_out_as_superlu_would():
    from sphfsi.fluid_service import multigrid
    M = sp.csr_matrix(np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, 0.0], [0.0, 0.0, 0.0]]))
    inverse = multigrid.dense_inverse(M)
    assert np.allclose(inverse[:2, :2] @ M.toarray()[:2, :2], np.eye(2))
    assert not inverse[2].any() and not inverse[:, 2].any()


def test_the_compiled_solve_gives_the_same_bits_on_one_thread_and_two():
    import numba
    from sphfsi.fluid_service import multigrid
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only on this machine")
    A, b = _larger_nonsymmetric(n_side=80, seed=6)   # 6400 rows: above multigrid.PARALLEL_ROWS
    assert A.shape[0] >= multigrid.PARALLEL_ROWS
    flat = multigrid.FlatHierarchy.from_pyamg(_rs_hierarchy(A))
    before = numba.get_num_threads()
    try:
        results = []
        for threads in (1, 2):
            numba.set_num_threads(threads)
            results.append(multigrid.amg_bicgstab(A, b, np.zeros_like(b), 1e-10 * np.linalg.norm(b), 100, flat))
    finally:
        numba.set_num_threads(before)
    (x1, it1, _), (x2, it2, _) = results
    assert it1 == it2 and np.array_equal(x1, x2)


def _random_triplets(rng, n, per_row):
    rows = np.repeat(np.arange(n), per_row)
    cols = np.concatenate([rng.choice(n, per_row, replace=False) for _ in range(n)])
    order = rng.permutation(len(rows))                  # the rows interleaved, as several blocks give them
    return rows[order], cols[order], rng.standard_normal(len(rows))


def test_the_compiled_csr_is_scipys_to_the_bit():
    rng = np.random.default_rng(11)
    rows, cols, vals = _random_triplets(rng, 300, 12)
    ref = sp.coo_matrix((vals, (rows, cols)), shape=(300, 300)).tocsr()
    ref.sort_indices()
    A = csr_from_triplets(rows, cols, vals, (300, 300))
    assert A.has_sorted_indices
    for got, want in ((A.indptr, ref.indptr), (A.indices, ref.indices), (A.data, ref.data)):
        assert got.dtype == want.dtype and np.array_equal(got, want)


def test_repeated_triplets_are_summed_as_scipy_sums_them():
    rows = np.array([0, 1, 0, 1, 0])
    cols = np.array([1, 0, 1, 1, 0])
    vals = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    A = csr_from_triplets(rows, cols, vals, (2, 2))
    assert np.array_equal(A.toarray(), [[5.0, 4.0], [2.0, 4.0]])


def _same_csr(A, B):
    return (A.shape == B.shape and np.array_equal(A.indptr, B.indptr) and np.array_equal(A.indices, B.indices)
            and np.array_equal(A.data, B.data))


def test_the_fluid_rows_built_from_the_pair_lists_are_the_triplets_csr_to_the_bit():
    # a jittered block over a wall, and one particle far from all (a row without neighbours: the mean diagonal)
    rng = np.random.default_rng(7)
    dx = 0.1
    h = 1.2 * dx
    fluid = lattice_block((0.0, 0.0), (1.0, 0.6), dx) + 0.1 * dx * rng.uniform(-1, 1, (60, 2))
    fluid = np.concatenate([fluid, [[5.0, 5.0]]])
    wall = lattice_block((-0.3, -0.3), (1.3, 0.0), dx)
    sets, vols = [fluid, wall], [dx * dx * rng.uniform(0.8, 1.2, len(fluid)), np.full(len(wall), dx * dx)]
    lists = [neighbour_lists(fluid, 2 * h), neighbour_lists(fluid, 2 * h, wall)]
    grads = [pair_gradients(fluid, s, *l, h) for s, l in zip(sets, lists)]
    alpha = rng.uniform(0.0, 1.0, len(fluid))
    # the reference: the triplets of every block, the fluid's rows kept, through csr_from_triplets
    blocks = [(0, k, *l, g) for k, (l, g) in enumerate(zip(lists, grads))]
    rows, cols, vals, n = matrix_triplets(blocks, sets, vols, h, np.concatenate([alpha, np.ones(len(wall))]))
    keep = len(rows) - n + len(fluid)
    reference = csr_from_triplets(rows[:keep], cols[:keep], vals[:keep], (len(fluid), n))
    indptr, indices, data, diag, at = laplacian_rows(fluid, alpha, [l[0] for l in lists], [l[1] for l in lists],
                                                     grads, sets, vols, h)
    empty = diag <= 0.0
    assert empty.sum() == 1 and empty[-1]
    diag[empty] = diag[~empty].mean()
    data[at[empty]] = diag[empty]
    assert _same_csr(stacked_csr([(indptr, indices, data)], (len(fluid), n)), reference)
    assert np.array_equal(diag, reference.diagonal())


def test_rows_grouped_with_a_diagonal_each_are_the_triplets_csr_to_the_bit():
    rng = np.random.default_rng(8)
    counts = rng.integers(0, 6, 40)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    cols = np.concatenate([rng.choice(100, c, replace=False) for c in counts]).astype(np.int64)
    vals, diagonal = rng.standard_normal(offsets[-1]), rng.standard_normal(40)
    rows = np.concatenate([np.repeat(np.arange(40), counts), np.arange(40)])
    reference = csr_from_triplets(rows, np.concatenate([cols, 100 + np.arange(40)]),
                                  np.concatenate([vals, diagonal]), (40, 140))
    built = stacked_csr([grouped_rows(offsets, cols, vals, 100, diagonal)], (40, 140))
    assert _same_csr(built, reference)
    # blocks of rows stacked: the second block's rows after the first's
    two = stacked_csr([grouped_rows(offsets, cols, vals, 100, diagonal)] * 2, (80, 140))
    assert _same_csr(two[40:], reference) and _same_csr(two[:40], reference)


def test_the_compiled_group_search_finds_scipys_groups():
    """Two groups of pure-Neumann rows (zero row sums), one of them anchored by a weighted row whose entries are
    stored zeros, and one isolated row: the unanchored rows and the grouping are what scipy's search gives."""
    from scipy.sparse.csgraph import connected_components
    blocks = []
    for size in (5, 4):
        L = 2.0 * np.eye(size) - np.eye(size, k=1) - np.eye(size, k=-1)
        L[0, 0] = L[-1, -1] = 1.0
        blocks.append(sp.csr_matrix(L))
    A = sp.block_diag(blocks + [sp.eye(1)]).tocsr()
    row = slice(A.indptr[5], A.indptr[6])   # the second group's first row weighted to zero off the diagonal
    A.data[row][A.indices[row] == 6] = 0.0  # (alpha = 0), the entry kept
    assert A[5, 6] == 0.0 and A.nnz == 3 * 5 - 2 + 3 * 4 - 2 + 1
    free, label = unanchored_rows(A)
    assert np.array_equal(free, [True] * 5 + [False] * 4 + [False])
    _, ref = connected_components(A, directed=True, connection="weak")
    same = label[:, None] == label[None, :]
    assert np.array_equal(same, ref[:, None] == ref[None, :])


def _rows(fluid, sets, vols, h, alpha, correction=None):
    lists = [neighbour_lists(fluid, 2 * h)] + [neighbour_lists(fluid, 2 * h, s) for s in sets[1:]]
    grads = [pair_gradients(fluid, s, *l, h) for s, l in zip(sets, lists)]
    indptr, indices, data, diag, at = laplacian_rows(fluid, alpha, [l[0] for l in lists], [l[1] for l in lists],
                                                     grads, sets, vols, h, correction=correction)
    n = sum(len(s) for s in sets)
    return stacked_csr([(indptr, indices, data)], (len(fluid), n)), lists, grads


def _corrections(fluid, sets, vols, lists, grads):
    from sphfsi.fluid_service.operators import invert_moments, moment_matrix
    M = np.zeros((len(fluid), 2, 2))
    for s, v, (off, nb), g in zip(sets, vols, lists, grads):
        moment_matrix(fluid, s, v, off, nb, g, M)
    return invert_moments(M)[0]


def _open_block(jitter):
    # a water block on a floor, open above: the rows next to the free surface have truncated supports
    rng = np.random.default_rng(11)
    dx = 0.05
    h = 1.2 * dx
    fluid = lattice_block((0.0, 0.0), (1.0, 0.5), dx)
    fluid = fluid + jitter * dx * rng.uniform(-1, 1, fluid.shape)
    wall = lattice_block((-0.15, -0.15), (1.15, 0.0), dx)
    return dx, h, [fluid, wall], [np.full(len(fluid), dx * dx), np.full(len(wall), dx * dx)]


def test_the_consistent_rows_are_exact_for_linear_fields_where_eq12_is_not():
    dx, h, sets, vols = _open_block(0.0)
    fluid = sets[0]
    alpha = np.ones(len(fluid))
    field = np.concatenate([3.0 + 2.0 * s[:, 0] - 7.0 * s[:, 1] for s in sets])   # linear everywhere
    standard, lists, grads = _rows(fluid, sets, vols, h, alpha)
    L = _corrections(fluid, sets, vols, lists, grads)
    consistent, _, _ = _rows(fluid, sets, vols, h, alpha, correction=L)
    # the rows below the top one and away from the block's open sides (the top row and the sides are the free
    # surface, P = 0 rows in a step; their half supports would take a weight below zero)
    below = (fluid[:, 1] < 0.5 - dx) & (fluid[:, 0] > dx) & (fluid[:, 0] < 1.0 - dx)
    surface = below & (fluid[:, 1] > 0.5 - 2 * h)
    scale = np.abs(standard.diagonal()).max() * 7.0 * dx
    assert np.abs(consistent @ field)[below].max() < 1e-11 * scale
    assert np.abs(standard @ field)[surface].max() > 1e-2 * scale     # Eq. 12 takes it for a curved field
    # the same stencil, and still an M-matrix: no positive entry off the diagonal
    assert np.array_equal(standard.indptr, consistent.indptr) and np.array_equal(standard.indices, consistent.indices)
    off = consistent.copy()
    off.setdiag(0.0)
    assert off.data.max() <= 1e-12 * np.abs(off.data).max()
    # in the full, symmetric supports of an undisturbed lattice the rows are Eq. 12's
    lattice = lattice_block((0.0, 0.0), (1.0, 1.0), dx)
    inner = inside_box(lattice, (3 * dx, 3 * dx), (1 - 3 * dx, 1 - 3 * dx))
    vol = [np.full(len(lattice), dx * dx)]
    plain, lists, grads = _rows(lattice, [lattice], vol, h, np.ones(len(lattice)))
    exact, _, _ = _rows(lattice, [lattice], vol, h, np.ones(len(lattice)),
                        correction=_corrections(lattice, [lattice], vol, lists, grads))
    diff = abs(plain - exact).tocsr()
    assert np.abs(diff[np.nonzero(inner)[0]].data).max(initial=0.0) < 1e-9 * np.abs(plain.data).max()


def test_on_a_disordered_cloud_the_consistent_rows_stay_m_matrix_rows_and_are_exact_where_they_can_be():
    dx, h, sets, vols = _open_block(0.15)
    fluid = sets[0]
    alpha = np.ones(len(fluid))
    field = np.concatenate([3.0 + 2.0 * s[:, 0] - 7.0 * s[:, 1] for s in sets])
    _, lists, grads = _rows(fluid, sets, vols, h, alpha)
    consistent, _, _ = _rows(fluid, sets, vols, h, alpha, correction=_corrections(fluid, sets, vols, lists, grads))
    off = consistent.copy()
    off.setdiag(0.0)
    assert off.data.max() <= 1e-12 * np.abs(off.data).max()
    residual = np.abs(consistent @ field) / (np.abs(consistent.diagonal()) * 7.0 * dx)
    # most rows take the whole correction (exact); the others only the share that keeps them M-matrix rows
    below = (fluid[:, 1] < 0.5 - 1.5 * dx) & (fluid[:, 0] > 1.5 * dx) & (fluid[:, 0] < 1.0 - 1.5 * dx)
    assert (residual[below] < 1e-11).mean() > 0.8


def test_a_correction_of_the_wrong_size_is_refused():
    dx = 0.1
    pos = lattice_block((0.0, 0.0), (0.5, 0.5), dx)
    off, nb = neighbour_lists(pos, 0.24)
    g = pair_gradients(pos, pos, off, nb, 0.12)
    with pytest.raises(ValueError, match="correction has shape"):
        laplacian_rows(pos, np.ones(len(pos)), [off], [nb], [g], [pos], [np.full(len(pos), 0.01)], 0.12,
                       correction=np.zeros((3, 2, 2)))
