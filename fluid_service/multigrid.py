"""The pressure solve's inner loop in compiled code: BiCGSTAB preconditioned by one algebraic-multigrid V-cycle.

    flat = FlatHierarchy.from_pyamg(ml)          # levels of a pyamg Ruge-Stuben hierarchy, in flat arrays
    x, iterations, code = amg_bicgstab(A, b, x0, atol, maxiter, flat)

pyamg builds the hierarchy (coarsening, interpolation); this module only applies it. pyamg's own V-cycle and
scipy's BiCGSTAB run level by level in Python: at the dam break's 3 200 particles a step's PPE took 21 ms, about
half of it interpreter work (a residual norm before and after every V-cycle used as a preconditioner, array
allocation per level, scipy's operator wrappers). Here the whole solve is one numba call.

The arithmetic is theirs, step for step: scipy's BiCGSTAB recursion (right preconditioned, stopping on the
recursion's residual norm below `atol`, iterations counted as scipy's callback counts them), pyamg's V-cycle
(forward Gauss-Seidel sweep from zero, residual, restriction, coarse correction, prolongation, backward sweep;
the sweeps as pyamg's amg_core.gauss_seidel: a row with a zero diagonal is left as it is). One difference: the
coarsest level is solved with its dense inverse (at most `max_coarse` = 500 rows, a 500 x 500 product) where
pyamg uses SuperLU, so results differ from pyamg's at round-off.
"""
import numba as nb
import numpy as np

# scipy's breakdown thresholds ("coming from original Fortran code"), kept so both stop alike
_BREAKDOWN = np.finfo(np.float64).eps ** 2

CONVERGED, NOT_CONVERGED, RHO_BREAKDOWN, OMEGA_BREAKDOWN = 0, 1, -10, -11


class FlatHierarchy:
    """A multigrid hierarchy's operators as flat arrays (each level's CSR arrays one after the other, with offset
    tables), the form the compiled V-cycle reads. Level 0's matrix is not kept: every solve passes its own (the
    hierarchy serves several steps' matrices, ppe.PressureSolver)."""

    def __init__(self, sizes, a_parts, p_parts, r_parts, coarse_inverse):
        self.sizes = np.asarray(sizes, dtype=np.int64)
        self.a = _concatenate(a_parts)         # levels 1 .. L-1 (level 0's comes with each solve)
        self.p = _concatenate(p_parts)         # interpolation from level l+1 to l, l = 0 .. L-2
        self.r = _concatenate(r_parts)         # restriction from level l to l+1
        self.coarse_inverse = np.ascontiguousarray(coarse_inverse, dtype=np.float64)
        self.offsets = np.concatenate(([0], np.cumsum(self.sizes))).astype(np.int64)

    @classmethod
    def from_pyamg(cls, ml) -> "FlatHierarchy":
        levels = ml.levels
        sizes = [lvl.A.shape[0] for lvl in levels]
        a_parts = [_csr(lvl.A) for lvl in levels[1:]]
        p_parts = [_csr(lvl.P) for lvl in levels[:-1]]
        r_parts = [_csr(lvl.R) for lvl in levels[:-1]]
        return cls(sizes, a_parts, p_parts, r_parts, dense_inverse(levels[-1].A))

    def arrays(self) -> tuple:
        return (self.sizes, self.offsets, *self.a, *self.p, *self.r, self.coarse_inverse)


def _csr(M):
    M = M.tocsr()
    return (np.ascontiguousarray(M.data, dtype=np.float64), np.ascontiguousarray(M.indices, dtype=np.int64),
            np.ascontiguousarray(M.indptr, dtype=np.int64))


def _concatenate(parts):
    """CSR matrices in one set of arrays: data, indices, indptr (each level's from 0), and where each starts."""
    data = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0)
    indices = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0, dtype=np.int64)
    indptr = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0, dtype=np.int64)
    nz_start = np.concatenate(([0], np.cumsum([len(p[0]) for p in parts]))).astype(np.int64)
    ptr_start = np.concatenate(([0], np.cumsum([len(p[2]) for p in parts]))).astype(np.int64)
    return data, indices, indptr, nz_start, ptr_start


def dense_inverse(A) -> np.ndarray:
    """The inverse of the coarsest matrix, as pyamg's SuperLU coarse solve would apply it: rows and columns that
    are empty are left out (their unknowns get zero). Raises numpy.linalg.LinAlgError if it is singular."""
    dense = np.asarray(A.toarray(), dtype=np.float64)
    keep = np.flatnonzero(np.any(dense != 0.0, axis=0))
    inverse = np.zeros_like(dense)
    inverse[np.ix_(keep, keep)] = np.linalg.inv(dense[np.ix_(keep, keep)])
    return inverse


def amg_bicgstab(A, b, x0, atol: float, maxiter: int, flat: FlatHierarchy):
    """BiCGSTAB from x0 on the CSR matrix A, preconditioned by one V-cycle of `flat`: (x, iterations, code),
    code CONVERGED, NOT_CONVERGED (maxiter reached) or a breakdown (RHO_BREAKDOWN, OMEGA_BREAKDOWN)."""
    x = np.array(x0, dtype=np.float64)
    iterations, code = _bicgstab(A.data.astype(np.float64, copy=False), A.indices.astype(np.int64),
                                 A.indptr.astype(np.int64), bool(A.has_canonical_format),
                                 np.asarray(b, dtype=np.float64), x, float(atol),
                                 int(maxiter), *flat.arrays())
    return x, int(iterations), int(code)


def vcycle(A, b, flat: FlatHierarchy) -> np.ndarray:
    """One V-cycle from zero on A z = b (the preconditioner alone, for tests)."""
    z = np.zeros(len(b))
    work = _work(flat.offsets)
    _vcycle(A.data.astype(np.float64, copy=False), A.indices.astype(np.int64), A.indptr.astype(np.int64),
            bool(A.has_canonical_format), np.asarray(b, dtype=np.float64), z, *work, *flat.arrays())
    return z


@nb.njit(cache=True)
def _work(offsets):
    """Every level's unknowns, right-hand sides and residuals, and where each finest-level row's diagonal
    starts (_forward_from_zero)."""
    total = offsets[-1]
    return np.zeros(total), np.zeros(total), np.zeros(total), np.zeros(offsets[1], dtype=np.int64)


# Rows from which a product or residual runs on numba's threads: each row's sum is the same whichever thread forms
# it, so the result does not depend on the thread count; below this a parallel loop's start costs more than it
# saves (the coarse levels)
PARALLEL_ROWS = 2000


@nb.njit(cache=True, inline="always")
def _row_dot(data, indices, indptr, x, i):
    s = 0.0
    for jj in range(indptr[i], indptr[i + 1]):
        s += data[jj] * x[indices[jj]]
    return s


@nb.njit(cache=True, parallel=True)
def _matvec_threads(data, indices, indptr, x, y):
    for i in nb.prange(len(indptr) - 1):
        y[i] = _row_dot(data, indices, indptr, x, i)


@nb.njit(cache=True)
def _matvec(data, indices, indptr, x, y):
    """y = A x (scipy's csr_matvec order)."""
    if len(indptr) - 1 >= PARALLEL_ROWS:
        _matvec_threads(data, indices, indptr, x, y)
        return
    for i in range(len(indptr) - 1):
        y[i] = _row_dot(data, indices, indptr, x, i)


@nb.njit(cache=True, parallel=True)
def _residual_threads(data, indices, indptr, x, b, r):
    for i in nb.prange(len(indptr) - 1):
        r[i] = b[i] - _row_dot(data, indices, indptr, x, i)


@nb.njit(cache=True)
def _residual(data, indices, indptr, x, b, r):
    """r = b - A x, the product formed first as pyamg's `b - A @ x` does."""
    if len(indptr) - 1 >= PARALLEL_ROWS:
        _residual_threads(data, indices, indptr, x, b, r)
        return
    for i in range(len(indptr) - 1):
        r[i] = b[i] - _row_dot(data, indices, indptr, x, i)


@nb.njit(cache=True, parallel=True)
def _dense_product(M, b, x):
    """x = M b, each row's sum in column order whichever thread forms it (the coarsest level's inverse: at the
    dam break 267 x 267, 65 us a product on one thread, two a BiCGSTAB iteration)."""
    for i in nb.prange(M.shape[0]):
        s = 0.0
        for j in range(M.shape[1]):
            s += M[i, j] * b[j]
        x[i] = s


@nb.njit(cache=True)
def _gauss_seidel(data, indices, indptr, x, b, forward):
    n = len(indptr) - 1
    for k in range(n):
        i = k if forward else n - 1 - k
        rsum = 0.0
        diag = 0.0
        for jj in range(indptr[i], indptr[i + 1]):
            j = indices[jj]
            if i == j:
                diag = data[jj]
            else:
                rsum += data[jj] * x[j]
        if diag != 0.0:
            x[i] = (b[i] - rsum) / diag


@nb.njit(cache=True)
def _forward_from_zero(data, indices, indptr, x, b, lower, split):
    """x = 0, then one forward Gauss-Seidel sweep on a matrix whose rows are sorted by column: the same bits as
    _gauss_seidel(forward=True) from zero, which reads x_j = 0 for every column j above the row; the row is read
    only up to its diagonal (the finest level's first sweep of every V-cycle: the captured dam-break solve 5.8-6.3
    -> 5.3-5.6 ms on one thread). pyamg's coarser levels come unsorted and keep the full sweep.
    Keeps each row's sum below the diagonal (lower) and where the rest of the row starts (split): the residual
    that follows goes on from there (_residual_from_lower)."""
    n = len(indptr) - 1
    for i in range(n):
        x[i] = 0.0
    for i in range(n):
        rsum = 0.0
        diag = 0.0
        jj = indptr[i]
        end = indptr[i + 1]
        while jj < end and indices[jj] < i:
            rsum += data[jj] * x[indices[jj]]
            jj += 1
        lower[i] = rsum
        split[i] = jj
        if jj < end and indices[jj] == i:
            diag = data[jj]
        if diag != 0.0:
            x[i] = (b[i] - rsum) / diag


@nb.njit(cache=True, inline="always")
def _rest_of_row(data, indices, indptr, x, b, lower, split, i):
    s = lower[i]      # the sum below the diagonal, as _row_dot forms it (x there has not changed since)
    for jj in range(split[i], indptr[i + 1]):
        s += data[jj] * x[indices[jj]]
    return b[i] - s


@nb.njit(cache=True, parallel=True)
def _residual_from_lower_threads(data, indices, indptr, x, b, lower, split, r):
    for i in nb.prange(len(indptr) - 1):
        r[i] = _rest_of_row(data, indices, indptr, x, b, lower, split, i)


@nb.njit(cache=True)
def _residual_from_lower(data, indices, indptr, x, b, lower, split, r):
    """r = b - A x after _forward_from_zero, the same bits as _residual: each row's sum goes on from the part
    below the diagonal that the sweep formed (the x it read is final), so only the rest of the row is read."""
    if len(indptr) - 1 >= PARALLEL_ROWS:
        _residual_from_lower_threads(data, indices, indptr, x, b, lower, split, r)
        return
    for i in range(len(indptr) - 1):
        r[i] = _rest_of_row(data, indices, indptr, x, b, lower, split, i)


@nb.njit(cache=True)
def _level(parts_data, parts_indices, parts_indptr, nz_start, ptr_start, k):
    """Views of matrix k of a concatenated set."""
    return (parts_data[nz_start[k]:nz_start[k + 1]], parts_indices[nz_start[k]:nz_start[k + 1]],
            parts_indptr[ptr_start[k]:ptr_start[k + 1]])


@nb.njit(cache=True)
def _system(lv, a0_data, a0_indices, a0_indptr, b0, z, xs, bs, offsets, a_data, a_indices, a_indptr, a_nz, a_ptr):
    """Level lv's matrix, unknowns and right-hand side: level 0's are the solve's own (A0, z, b0)."""
    if lv == 0:
        return a0_data, a0_indices, a0_indptr, z, b0
    ad, ai, ap = _level(a_data, a_indices, a_indptr, a_nz, a_ptr, lv - 1)
    return ad, ai, ap, xs[offsets[lv]:offsets[lv + 1]], bs[offsets[lv]:offsets[lv + 1]]


@nb.njit(cache=True)
def _vcycle(a0_data, a0_indices, a0_indptr, sorted0, b0, z, xs, bs, rs, split, sizes, offsets,
            a_data, a_indices, a_indptr, a_nz, a_ptr, p_data, p_indices, p_indptr, p_nz, p_ptr,
            r_data, r_indices, r_indptr, r_nz, r_ptr, coarse_inverse):
    """z = one V-cycle from zero on A0 z = b0. xs, bs, rs: work space of every level's size, laid out by
    `offsets`, and split of the finest level's (_work). Level 0 is A0 with b0 and z themselves; sorted0: its rows are sorted by column, each column once."""
    levels = len(sizes)
    if levels == 1:   # the whole system is the coarsest level
        _dense_product(coarse_inverse, b0, z)
        return
    # down: smooth from zero, restrict the residual
    for lv in range(levels - 1):
        ad, ai, ap, x, b = _system(lv, a0_data, a0_indices, a0_indptr, b0, z, xs, bs, offsets, a_data, a_indices,
                                   a_indptr, a_nz, a_ptr)
        r = rs[offsets[lv]:offsets[lv + 1]]
        if lv == 0 and sorted0:
            lower = xs[offsets[0]:offsets[1]]    # level 0's unknowns are z: its room in xs is free
            _forward_from_zero(ad, ai, ap, x, b, lower, split)
            _residual_from_lower(ad, ai, ap, x, b, lower, split, r)
        else:
            x[:] = 0.0
            _gauss_seidel(ad, ai, ap, x, b, True)
            _residual(ad, ai, ap, x, b, r)
        rd, ri, rp = _level(r_data, r_indices, r_indptr, r_nz, r_ptr, lv)
        _matvec(rd, ri, rp, r, bs[offsets[lv + 1]:offsets[lv + 2]])
    # coarsest: its dense inverse
    c = levels - 1
    _dense_product(coarse_inverse, bs[offsets[c]:offsets[c + 1]], xs[offsets[c]:offsets[c + 1]])
    # up: interpolate the correction, smooth backwards
    for lv in range(levels - 2, -1, -1):
        ad, ai, ap, x, b = _system(lv, a0_data, a0_indices, a0_indptr, b0, z, xs, bs, offsets, a_data, a_indices,
                                   a_indptr, a_nz, a_ptr)
        pd, pi, pp = _level(p_data, p_indices, p_indptr, p_nz, p_ptr, lv)
        correction = rs[offsets[lv]:offsets[lv + 1]]   # the residual is spent: reuse its room
        _matvec(pd, pi, pp, xs[offsets[lv + 1]:offsets[lv + 2]], correction)
        for i in range(sizes[lv]):
            x[i] += correction[i]
        _gauss_seidel(ad, ai, ap, x, b, False)


@nb.njit(cache=True)
def _bicgstab(data, indices, indptr, sorted0, b, x, atol, maxiter, sizes, offsets,
              a_data, a_indices, a_indptr, a_nz, a_ptr, p_data, p_indices, p_indptr, p_nz, p_ptr,
              r_data, r_indices, r_indptr, r_nz, r_ptr, coarse_inverse):
    """scipy.sparse.linalg.bicgstab's recursion with M = one V-cycle; x updated in place. Returns (iterations
    completed, code)."""
    n = len(b)
    xs, bs, rs, split = _work(offsets)
    r = np.empty(n)
    if np.any(x != 0.0):
        _residual(data, indices, indptr, x, b, r)
    else:
        r[:] = b
    rtilde = r.copy()
    p = np.zeros(n)
    v = np.zeros(n)
    s = np.empty(n)
    t = np.empty(n)
    phat = np.empty(n)
    shat = np.empty(n)
    rho_prev = 1.0
    omega = 1.0
    alpha = 1.0
    for iteration in range(maxiter):
        if np.sqrt(np.dot(r, r)) < atol:
            return iteration, CONVERGED
        rho = np.dot(rtilde, r)
        if np.abs(rho) < _BREAKDOWN:
            return iteration, RHO_BREAKDOWN
        if iteration > 0:
            if np.abs(omega) < _BREAKDOWN:
                return iteration, OMEGA_BREAKDOWN
            beta = (rho / rho_prev) * (alpha / omega)
            for i in range(n):   # p = (p - omega v) beta + r, in scipy's three steps
                q = p[i] - omega * v[i]
                q = q * beta
                p[i] = q + r[i]
        else:
            p[:] = r
        _vcycle(data, indices, indptr, sorted0, p, phat, xs, bs, rs, split, sizes, offsets, a_data, a_indices, a_indptr, a_nz,
                a_ptr, p_data, p_indices, p_indptr, p_nz, p_ptr, r_data, r_indices, r_indptr, r_nz, r_ptr,
                coarse_inverse)
        _matvec(data, indices, indptr, phat, v)
        rv = np.dot(rtilde, v)
        if rv == 0.0:
            return iteration, OMEGA_BREAKDOWN
        alpha = rho / rv
        for i in range(n):
            r[i] -= alpha * v[i]
        s[:] = r
        if np.sqrt(np.dot(s, s)) < atol:
            for i in range(n):
                x[i] += alpha * phat[i]
            return iteration, CONVERGED
        _vcycle(data, indices, indptr, sorted0, s, shat, xs, bs, rs, split, sizes, offsets, a_data, a_indices, a_indptr, a_nz,
                a_ptr, p_data, p_indices, p_indptr, p_nz, p_ptr, r_data, r_indices, r_indptr, r_nz, r_ptr,
                coarse_inverse)
        _matvec(data, indices, indptr, shat, t)
        omega = np.dot(t, s) / np.dot(t, t)
        for i in range(n):
            x[i] += alpha * phat[i]
        for i in range(n):
            x[i] += omega * shat[i]
        for i in range(n):
            r[i] -= omega * t[i]
        rho_prev = rho
    return maxiter, NOT_CONVERGED
