"""Cell-linked-list neighbour search in 2-D, O(N), returning compressed (CSR) neighbour lists.

The lists are used by every operator: pair k of query particle a is (a, neighbours[k]) for
offsets[a] <= k < offsets[a + 1]. Query and source sets may differ (fluid-wall, fluid-structure pairs).
"""
import math

import numba as nb
import numpy as np

from .reductions import all_finite

# A dense cell grid is the fastest structure for a compact 2-D particle cloud; a cloud spread far beyond its
# particle count (a stray particle kilometres away) would make it huge, so refuse instead of allocating.
MAX_CELLS_PER_SOURCE = 64
MAX_CELLS_FLOOR = 1 << 20


@nb.njit(cache=True, nogil=True)
def bucket_offsets(keys, n_buckets):
    """CSR offsets of items grouped by an integer key in [0, n_buckets): item counts per key, cumulated (length
    n_buckets + 1; bucket b's items go to offsets[b] .. offsets[b + 1])."""
    offsets = np.zeros(n_buckets + 1, dtype=np.int64)
    for k in range(keys.shape[0]):
        offsets[keys[k] + 1] += 1
    for b in range(n_buckets):
        offsets[b + 1] += offsets[b]
    return offsets


@nb.njit(cache=True, nogil=True)
def _bin_sources(src, radius, x0, y0, nx, ny):
    """Counting sort of source particles into cells. Returns (cell_start, order)."""
    n = src.shape[0]
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(max(int((src[i, 0] - x0) / radius), 0), nx - 1)
        cy = min(max(int((src[i, 1] - y0) / radius), 0), ny - 1)
        cell_of[i] = cy * nx + cx
    count = bucket_offsets(cell_of, nx * ny)
    fill = count[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return count, order


@nb.njit(cache=True, inline="always")
def _scan(a, query, cell_src, radius, x0, y0, nx, ny, cell_start, order, exclude_self, out, k, limit, spare):
    """Visit the sources within radius of query particle a (cell_src: the source positions in cell order);
    write the first `limit` of them to out[k:]. Returns their count.

    The three cells of a row of the 3 x 3 block around the particle's cell are consecutive in cell order, so
    each row is one run of sources. With `spare`, out[k + limit] is room the caller does not read: every
    candidate is written and the count advances only for those within radius, a test without a branch (the
    fluid's own search at the dam break: 1.27 -> 0.73 ms; the branch is taken for about 2 candidates in 5, the
    worst case for its prediction). Without it only neighbours are written (a list written in place)."""
    r2 = radius * radius
    qx = query[a, 0]
    qy = query[a, 1]
    cx = int(math.floor((qx - x0) / radius))
    cy = int(math.floor((qy - y0) / radius))
    jx0 = max(cx - 1, 0)
    jx1 = min(cx + 2, nx)
    m = 0
    if jx1 <= jx0:       # beyond the grid's sides (a query set wider than the sources)
        return m
    for jy in range(max(cy - 1, 0), min(cy + 2, ny)):
        row = jy * nx
        for s in range(cell_start[row + jx0], cell_start[row + jx1]):
            dx = qx - cell_src[s, 0]
            dy = qy - cell_src[s, 1]
            b = order[s]
            near = dx * dx + dy * dy < r2 and not (exclude_self and b == a)
            if spare:
                if m <= limit:
                    out[k + m] = b
                m += near
            elif near:
                if m < limit:
                    out[k + m] = b
                m += 1
    return m


# neighbours a query particle's list holds in the search's one pass (a fluid particle has about 20 at
# h = 1.2 dx); a particle with more is searched a second time
_FIRST_PASS = 40


@nb.njit(cache=True, parallel=True, nogil=True)
def _search(query, src, radius, x0, y0, nx, ny, cell_start, order, exclude_self):
    # one pass into a fixed-width buffer, then the CSR arrays allocated once, exactly; the rare longer lists are
    # searched again. The sources are read in cell order, from a copy laid out that way (cache-friendly).
    nq = query.shape[0]
    cell_src = np.empty((order.shape[0], 2))
    for s in nb.prange(order.shape[0]):
        cell_src[s, 0] = src[order[s], 0]
        cell_src[s, 1] = src[order[s], 1]
    counts = np.zeros(nq + 1, dtype=np.int64)
    width = _FIRST_PASS + 1     # a list's room and the spare slot of the branch-free scan
    first = np.empty(nq * width, dtype=np.int64)
    for a in nb.prange(nq):
        counts[a + 1] = _scan(a, query, cell_src, radius, x0, y0, nx, ny, cell_start, order, exclude_self, first,
                              a * width, _FIRST_PASS, True)
    for a in range(nq):
        counts[a + 1] += counts[a]
    nbrs = np.empty(counts[nq], dtype=np.int64)
    for a in nb.prange(nq):
        m = counts[a + 1] - counts[a]
        if m <= _FIRST_PASS:
            for j in range(m):
                nbrs[counts[a] + j] = first[a * width + j]
        else:   # in place: a spare slot would be the next particle's first
            _scan(a, query, cell_src, radius, x0, y0, nx, ny, cell_start, order, exclude_self, nbrs, counts[a], m,
                  False)
    return counts, nbrs


def neighbour_lists(query: np.ndarray, radius: float, source: np.ndarray | None = None):
    """All source particles strictly within `radius` of each query particle.

    With `source` omitted the query set is searched against itself and a particle is not its own neighbour.
    Returns (offsets, neighbours) as int64 arrays. Neighbour order within a list is by cell, then by index.
    """
    query = np.ascontiguousarray(query, dtype=np.float64)
    same = source is None
    src = query if same else np.ascontiguousarray(source, dtype=np.float64)
    if not radius > 0.0:
        raise ValueError(f"neighbour search radius must be positive, got {radius}")
    if src.shape[0] == 0 or query.shape[0] == 0:
        return np.zeros(query.shape[0] + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if not (all_finite(query) and (same or all_finite(src))):
        raise ValueError("neighbour search given non-finite particle positions")
    x0, y0, nx, ny = _grid(src, radius)
    cell_start, order = _bin_sources(src, radius, x0, y0, nx, ny)
    return _search(query, src, radius, x0, y0, nx, ny, cell_start, order, same)


@nb.njit(cache=True, nogil=True)
def _bounds(src):
    """(x min, y min, x max, y max) of a non-empty (n, 2) array: one pass instead of numpy's strided reductions
    along axis 0 (0.2 ms for 3 200 particles, six times a fluid step)."""
    x0 = x1 = src[0, 0]
    y0 = y1 = src[0, 1]
    for i in range(1, src.shape[0]):
        x = src[i, 0]
        y = src[i, 1]
        x0 = min(x0, x)
        x1 = max(x1, x)
        y0 = min(y0, y)
        y1 = max(y1, y)
    return x0, y0, x1, y1


def _grid(src: np.ndarray, radius: float):
    """(x0, y0, nx, ny): the cell grid of side `radius` over the source particles (a search's and its reversal's)."""
    x0, y0, x1, y1 = _bounds(src)
    x0 -= 1e-9 * radius
    y0 -= 1e-9 * radius
    nx = int((x1 - x0) / radius) + 1
    ny = int((y1 - y0) / radius) + 1
    if nx * ny > max(MAX_CELLS_PER_SOURCE * src.shape[0], MAX_CELLS_FLOOR):
        raise ValueError(
            f"particles spread over {x1 - x0:.3g} m x {y1 - y0:.3g} m, {nx * ny} search cells for "
            f"{src.shape[0]} particles: a particle has left the domain")
    return x0, y0, nx, ny


@nb.njit(cache=True, nogil=True)
def _transpose(offsets, nbrs, n_targets, order):
    counts = bucket_offsets(nbrs, n_targets)
    fill = counts[:-1].copy()
    out = np.empty(nbrs.shape[0], dtype=np.int64)
    for s in range(order.shape[0]):   # the queries in the order a search would visit them as sources
        a = order[s]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            out[fill[b]] = a
            fill[b] += 1
    return counts, out


def reversed_lists(offsets: np.ndarray, nbrs: np.ndarray, query: np.ndarray, radius: float, n_source: int):
    """The lists of neighbour_lists(source, radius, query) from those of neighbour_lists(query, radius, source)
    without a second search: the same pairs (the distance test is symmetric to the bit), in the same order
    (by the query particles' cell in a grid built on them, then by index, as a search over them visits them)."""
    query = np.ascontiguousarray(query, dtype=np.float64)
    if query.shape[0] == 0 or n_source == 0:
        return np.zeros(n_source + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    _, order = _bin_sources(query, radius, *_grid(query, radius))
    return _transpose(offsets, nbrs, n_source, order)


def pair_index(offsets: np.ndarray) -> np.ndarray:
    """The first particle of every pair of a CSR list (expands offsets)."""
    return np.repeat(np.arange(offsets.shape[0] - 1, dtype=np.int64), np.diff(offsets))
