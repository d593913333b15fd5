"""Shared SPH core: kernel moments, neighbour search against brute force, gradient correction."""
import numpy as np
import pytest

from sphfsi.core.correction import correction_matrices
from sphfsi.core.kernel import pair_kernels, self_value, w
from sphfsi.core.neighbours import neighbour_lists, pair_index


def lattice(n, dx):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return np.column_stack([(i.ravel() + 0.5) * dx, (j.ravel() + 0.5) * dx])


def brute_force(query, source, radius, same):
    d2 = ((query[:, None, :] - source[None, :, :]) ** 2).sum(-1)
    hits = d2 < radius * radius
    if same:
        np.fill_diagonal(hits, False)
    return [set(np.nonzero(row)[0]) for row in hits]


def as_sets(offsets, nbrs):
    return [set(nbrs[offsets[a]:offsets[a + 1]]) for a in range(len(offsets) - 1)]


def test_kernel_normalisation_and_zero_gradient_inside_lattice():
    dx = 0.01
    h = 1.2 * dx
    pos = lattice(21, dx)
    vol = np.full(len(pos), dx * dx)
    offsets, nbrs = neighbour_lists(pos, 2 * h)
    wab, gab = pair_kernels(pos, pos, offsets, nbrs, h)
    centre = 10 * 21 + 10
    sl = slice(offsets[centre], offsets[centre + 1])
    total = vol[centre] * self_value(h) + (vol[nbrs[sl]] * wab[sl]).sum()
    assert abs(total - 1.0) < 5e-3, total  # lattice quadrature of the kernel, exact only as dx -> 0
    grad = (vol[nbrs[sl], None] * gab[sl]).sum(axis=0)
    assert np.abs(grad).max() < 1e-10 / h


def test_kernel_integrates_to_one_and_is_compact():
    h = 1.0
    r = np.linspace(0, 2.0, 20001)
    vals = np.array([w(x, h) for x in r])
    integral = np.trapezoid(2 * np.pi * r * vals, r)
    assert abs(integral - 1.0) < 1e-6
    assert w(2.0, h) == 0.0 and w(2.5, h) == 0.0


@pytest.mark.parametrize("layout", ["random", "clustered"])
def test_neighbour_search_matches_brute_force(layout):
    rng = np.random.default_rng(7)
    if layout == "random":
        pos = rng.uniform(0, 1, size=(1500, 2))
    else:  # dense clusters plus a sparse background and exact duplicates
        centres = rng.uniform(0, 1, size=(5, 2))
        pos = np.concatenate([c + 0.01 * rng.standard_normal((250, 2)) for c in centres]
                             + [rng.uniform(-0.5, 1.5, size=(200, 2)), centres])
    radius = 0.05
    offsets, nbrs = neighbour_lists(pos, radius)
    assert as_sets(offsets, nbrs) == brute_force(pos, pos, radius, True)
    other = rng.uniform(-0.2, 1.2, size=(400, 2))
    offsets, nbrs = neighbour_lists(other, radius, pos)
    assert as_sets(offsets, nbrs) == brute_force(other, pos, radius, False)
    assert np.array_equal(pair_index(offsets), np.repeat(np.arange(len(other)), np.diff(offsets)))


def test_each_list_is_ordered_by_cell_then_index_however_long_it_is():
    """The one-pass search keeps up to a fixed count per particle and searches longer lists again: both kinds come
    out in the documented order (every floating-point sum over a list follows it)."""
    rng = np.random.default_rng(3)
    pos = np.concatenate([0.5 + 0.01 * rng.standard_normal((300, 2)), rng.uniform(0, 1, size=(600, 2))])
    radius = 0.05
    offsets, nbrs = neighbour_lists(pos, radius)
    lengths = np.diff(offsets)
    assert lengths.max() > 100 and (lengths[lengths > 0] < 40).any()   # both kinds of list are there
    x0, y0 = pos.min(axis=0) - 1e-9 * radius
    nx = int((pos[:, 0].max() - x0) / radius) + 1
    cell = (np.minimum(((pos[:, 1] - y0) / radius).astype(int), 10 ** 6) * nx
            + ((pos[:, 0] - x0) / radius).astype(int))
    for a in range(len(pos)):
        b = nbrs[offsets[a]:offsets[a + 1]]
        key = cell[b] * len(pos) + b
        assert (np.diff(key) > 0).all(), a


def test_neighbour_search_rejects_a_particle_far_outside():
    pos = np.concatenate([lattice(10, 0.01), [[1e4, 1e4]]])
    with pytest.raises(ValueError, match="left the domain"):
        neighbour_lists(pos, 0.024)


def test_corrected_gradient_exact_for_linear_field_at_edges_and_corners():
    dx = 0.01
    h = 1.2 * dx
    rng = np.random.default_rng(3)
    pos = lattice(12, dx) + 0.1 * dx * rng.standard_normal((144, 2))  # disordered, with a free boundary
    vol = np.full(len(pos), dx * dx)
    offsets, nbrs = neighbour_lists(pos, 2 * h)
    _, gab = pair_kernels(pos, pos, offsets, nbrs, h)
    L, ok = correction_matrices(pos, pos, vol, offsets, nbrs, gab)
    assert ok.all()
    f = 3.0 * pos[:, 0] - 2.0 * pos[:, 1] + 1.0
    a = pair_index(offsets)
    g = np.einsum("kij,kj->ki", L[a], gab)
    grad = np.zeros((len(pos), 2))
    np.add.at(grad, a, (vol[nbrs] * (f[nbrs] - f[a]))[:, None] * g)
    assert np.abs(grad - [3.0, -2.0]).max() < 1e-10


def test_correction_falls_back_to_identity_where_singular():
    dx = 0.01
    h = 1.2 * dx
    line = np.column_stack([np.arange(5) * dx, np.zeros(5)])  # collinear: moment matrix singular
    pos = np.concatenate([line, [[1.0, 1.0]]])  # plus an isolated particle with no neighbour
    vol = np.full(len(pos), dx * dx)
    offsets, nbrs = neighbour_lists(pos, 2 * h)
    _, gab = pair_kernels(pos, pos, offsets, nbrs, h)
    L, ok = correction_matrices(pos, pos, vol, offsets, nbrs, gab)
    assert not ok.any()
    assert np.array_equal(L, np.broadcast_to(np.eye(2), L.shape))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reversed_lists_are_the_search_the_other_way_to_the_bit(seed):
    from sphfsi.core.neighbours import neighbour_lists, reversed_lists
    rng = np.random.default_rng(seed)
    radius = 0.05
    fluid = rng.uniform(0.0, 1.0, (700, 2))
    wall = np.concatenate([rng.uniform(-0.2, 1.2, (150, 2)),      # some beyond the fluid's grid
                           fluid[:20] + 1e-3])                     # some on top of fluid particles
    forward = neighbour_lists(fluid, radius, wall)
    offsets, nbrs = reversed_lists(*forward, fluid, radius, len(wall))
    expected_offsets, expected_nbrs = neighbour_lists(wall, radius, fluid)
    assert np.array_equal(offsets, expected_offsets) and np.array_equal(nbrs, expected_nbrs)


def test_reversed_lists_of_an_empty_set():
    from sphfsi.core.neighbours import neighbour_lists, reversed_lists
    fluid = np.zeros((0, 2))
    wall = np.array([[0.0, 0.0], [1.0, 1.0]])
    offsets, nbrs = reversed_lists(*neighbour_lists(fluid, 0.1, wall), fluid, 0.1, len(wall))
    assert offsets.tolist() == [0, 0, 0] and nbrs.size == 0
