"""Fixed-point accelerations of implicit partitioned coupling.

Per coupling window the implicit scheme iterates on the interface displacement x (a flat vector): the fluid is
driven by x, its loads drive the solid, and the solid returns x_tilde = H(x). The residual is r = x_tilde - x;
the window has converged when r is small. Plain iteration x_{k+1} = x_tilde_k converges only if H is a
contraction, which the added-mass effect of a light structure in a dense fluid breaks; the classes here turn
the sequence of (x_k, x_tilde_k) into a better next x_{k+1}:

    ConstantRelaxation  x_{k+1} = x_k + omega r_k
    Aitken              the same with omega_k fitted to the last two residuals
                        (Kuettler & Wall 2008, Comput. Mech. 43:61-72; Irons & Tuck 1969)
    IQNILS              interface quasi-Newton, inverse Jacobian of the residual from a least-squares fit to
                        the differences of past iterations (Degroote, Bathe & Vierendeels 2009,
                        Comput. Struct. 87:793-801)

All share one interface (preCICE-like): start_window() at the start of each coupling window, then
update(x, x_tilde) -> x_next per iteration; the loop that calls them, with the residual that ends it, is
iteration.iterate_window. Nothing here knows about SPH; it is pure numpy.
"""
import inspect
import math

import numpy as np


def _check_omega(value, what: str) -> float:
    # NaN fails the comparison, so it is rejected too
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0.0 < value <= 1.0:
        raise ValueError(f"{what} must be in (0, 1], got {value!r}")
    return float(value)


def _pair(x, x_tilde) -> tuple[np.ndarray, np.ndarray]:
    """Both vectors as 1-D float64 arrays of equal length, finite. Never a view that the caller could change
    later through its own array: the accelerations keep x_tilde in their history."""
    x = np.array(x, dtype=np.float64, copy=True)
    x_tilde = np.array(x_tilde, dtype=np.float64, copy=True)
    if x.ndim != 1 or x_tilde.shape != x.shape:
        raise ValueError(f"x and x_tilde must be 1-D of equal length, got shapes {x.shape} and {x_tilde.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(x_tilde))):
        raise ValueError("non-finite interface displacement (x or x_tilde); the coupled solve has failed")
    return x, x_tilde


class Acceleration:
    """Interface of a fixed-point acceleration.

    start_window(): called at the start of every coupling window (also before the first one, harmlessly);
        drops the iteration history of the window before, or keeps as much of it as the method reuses.
    update(x, x_tilde) -> x_next: one iteration; x the displacement sent to the fluid, x_tilde = H(x) the one the
        solid returned. Returns a new array; the inputs are not modified.
    state() -> dict, set_state(dict): the history (IQN-ILS columns, Aitken's factor), for checkpoints.
    name: the kind as spelled in case files and make_acceleration.
    """
    name = "base"

    def start_window(self) -> None:
        raise NotImplementedError

    def update(self, x, x_tilde) -> np.ndarray:
        raise NotImplementedError

    def get_state(self) -> dict:
        """What the method has learnt so far (a checkpoint's part of it): arrays and numbers."""
        return {}

    def set_state(self, state: dict) -> None:
        """Go on from a state(); its parameters (omega, reuse_windows) are the case's, not part of it."""

    def __repr__(self):
        return f"{type(self).__name__}({self.name})"


class ConstantRelaxation(Acceleration):
    """x_{k+1} = x_k + omega r_k, r_k = x_tilde_k - x_k. Converges for a linear H with eigenvalues lambda < 1
    when omega < 2 / (1 - lambda_min); the rate max |1 - omega (1 - lambda)| is what Aitken and IQN-ILS improve."""
    name = "constant"

    def __init__(self, omega: float):
        self.omega = _check_omega(omega, "constant relaxation omega")

    def start_window(self) -> None:
        pass  # no history

    def update(self, x, x_tilde) -> np.ndarray:
        x, x_tilde = _pair(x, x_tilde)
        return x + self.omega * (x_tilde - x)


class Aitken(Acceleration):
    """Aitken dynamic relaxation, x_{k+1} = x_k + omega_k r_k with (Kuettler & Wall 2008)

        omega_k = -omega_{k-1} r_{k-1} . (r_k - r_{k-1}) / |r_k - r_{k-1}|^2,

    the secant step of the residual projected on the last residual difference. |omega_k| is clipped to
    max_omega (keeping its sign): a near-stagnant residual makes the secant slope tiny and the step huge.

    The first iteration of each window uses initial_omega, not the last omega of the window before. The carried
    omega is fitted to the end of the previous window's iteration, where the residual differences are round-off
    sized; restarting from a known-safe factor costs an iteration at most and never starts a window with a
    wild step. If r_k = r_{k-1} exactly (zero denominator) the previous omega is kept."""
    name = "aitken"

    def __init__(self, initial_omega: float, max_omega: float = 1.0):
        self.initial_omega = _check_omega(initial_omega, "Aitken initial_omega")
        if not isinstance(max_omega, (int, float)) or not initial_omega <= max_omega < math.inf:
            raise ValueError(f"Aitken max_omega must be finite and >= initial_omega = {initial_omega}, "
                             f"got {max_omega!r}")
        self.max_omega = float(max_omega)
        self.omega = self.initial_omega
        self._r_prev = None

    def start_window(self) -> None:
        self.omega = self.initial_omega
        self._r_prev = None

    def update(self, x, x_tilde) -> np.ndarray:
        x, x_tilde = _pair(x, x_tilde)
        r = x_tilde - x
        if self._r_prev is None:
            self.omega = self.initial_omega
        else:
            if self._r_prev.shape != r.shape:
                raise ValueError(f"interface size changed within a window: {self._r_prev.size} -> {r.size}")
            dr = r - self._r_prev
            denom = float(dr @ dr)
            if denom > 0.0:
                omega = -self.omega * float(self._r_prev @ dr) / denom
                self.omega = math.copysign(min(abs(omega), self.max_omega), omega)
        self._r_prev = r
        return x + self.omega * r

    def get_state(self) -> dict:
        return {"omega": self.omega, "r_prev": self._r_prev}

    def set_state(self, state: dict) -> None:
        self.omega = float(state["omega"])
        self._r_prev = _copy(state["r_prev"])


class IQNILS(Acceleration):
    """Interface quasi-Newton with an inverse Jacobian from a least-squares model, IQN-ILS
    (Degroote, Bathe & Vierendeels 2009).

    From the iterations so far, newest first, the columns
        V = [r_k - r_{k-1}, r_{k-1} - r_{k-2}, ...],   W = [x_tilde_k - x_tilde_{k-1}, ...]
    give a model of how x_tilde and r respond to a change of x. The next step is the combination of past
    changes that best cancels the current residual,
        c = argmin ||V c + r_k||    (V = Q R, R c = -Q^T r_k),    x_{k+1} = x_tilde_k + W c.
    For a linear H on an n-vector, n independent columns make the model exact, so (in exact arithmetic) the window
    converges in at most n + 2 evaluations of H; in practice far fewer, as only the modes the residual excites matter.

    Without columns (first iteration of a window, no reused ones) the step is constant relaxation with
    initial_omega. Columns of the last reuse_windows windows are kept in start_window(): the Jacobian changes
    little between windows, so old columns start the new window with a model instead of a relaxation step.

    QR filter: a column that is (nearly) a combination of newer ones makes R ill-conditioned and the
    coefficients c meaningless. A column whose |R_ii| <= filter_tol ||R||_F is removed from the history for good
    (newest first, so the older, dependent one goes) and the factorisation redone; at most len(x) columns are
    kept, the newest.
    """
    name = "iqn_ils"

    def __init__(self, initial_omega: float, reuse_windows: int = 0, filter_tol: float = 1e-10):
        self.initial_omega = _check_omega(initial_omega, "IQN-ILS initial_omega")
        if not isinstance(reuse_windows, int) or isinstance(reuse_windows, bool) or reuse_windows < 0:
            raise ValueError(f"IQN-ILS reuse_windows must be an integer >= 0, got {reuse_windows!r}")
        if not isinstance(filter_tol, (int, float)) or not 0.0 <= filter_tol < 1.0:
            raise ValueError(f"IQN-ILS filter_tol must be in [0, 1), got {filter_tol!r}")
        self.reuse_windows = reuse_windows
        self.filter_tol = float(filter_tol)
        self._window = 0
        # history, newest first: residual differences, x_tilde differences, window index of each column
        self._v: list[np.ndarray] = []
        self._w: list[np.ndarray] = []
        self._tag: list[int] = []
        self._r_prev = None
        self._xt_prev = None
        self.filtered = 0  # columns removed by the QR filter so far (for the log)

    @property
    def columns(self) -> int:
        return len(self._v)

    def start_window(self) -> None:
        self._window += 1
        oldest = self._window - self.reuse_windows
        keep = [i for i, t in enumerate(self._tag) if t >= oldest]
        self._v = [self._v[i] for i in keep]
        self._w = [self._w[i] for i in keep]
        self._tag = [self._tag[i] for i in keep]
        self._r_prev = None
        self._xt_prev = None

    def update(self, x, x_tilde) -> np.ndarray:
        x, x_tilde = _pair(x, x_tilde)
        r = x_tilde - x
        if self._v and self._v[0].shape != r.shape:
            raise ValueError(f"interface size changed: history has {self._v[0].size} entries, got {r.size}")
        if self._r_prev is not None:
            self._v.insert(0, r - self._r_prev)
            self._w.insert(0, x_tilde - self._xt_prev)
            self._tag.insert(0, self._window)
        self._r_prev = r
        self._xt_prev = x_tilde
        del self._v[r.size:], self._w[r.size:], self._tag[r.size:]   # more than n columns are dependent

        q, rr = self._filtered_qr()
        if q is None:
            return x + self.initial_omega * r
        c = _back_substitute(rr, -(q.T @ r))
        return x_tilde + np.column_stack(self._w) @ c

    def get_state(self) -> dict:
        return {"window": self._window, "v": [c.copy() for c in self._v], "w": [c.copy() for c in self._w],
                "tag": list(self._tag), "r_prev": self._r_prev, "xt_prev": self._xt_prev, "filtered": self.filtered}

    def set_state(self, state: dict) -> None:
        if not len(state["v"]) == len(state["w"]) == len(state["tag"]):
            raise ValueError("IQN-ILS state: the columns V, W and their window tags differ in number")
        self._window = int(state["window"])
        self._v = [_copy(c) for c in state["v"]]
        self._w = [_copy(c) for c in state["w"]]
        self._tag = [int(t) for t in state["tag"]]
        self._r_prev, self._xt_prev = _copy(state["r_prev"]), _copy(state["xt_prev"])
        self.filtered = int(state["filtered"])

    def _filtered_qr(self):
        while self._v:
            q, rr = np.linalg.qr(np.column_stack(self._v))
            diag = np.abs(np.diag(rr))
            bad = np.flatnonzero(diag <= self.filter_tol * np.linalg.norm(rr))
            if bad.size == 0:
                return q, rr
            # only the first bad column is surely dependent; removing it changes the later diagonal entries
            i = int(bad[0])
            del self._v[i], self._w[i], self._tag[i]
            self.filtered += 1
        return None, None


def _copy(a):
    """A state's vector as this module keeps them: a float64 copy (None stays None)."""
    return None if a is None else np.array(a, dtype=np.float64)


def _back_substitute(rr: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve the upper-triangular R c = b (the filter has made every diagonal entry nonzero)."""
    n = rr.shape[1]
    c = np.zeros(n)
    for i in range(n - 1, -1, -1):
        c[i] = (b[i] - rr[i, i + 1:] @ c[i + 1:]) / rr[i, i]
    return c


_KINDS = {"constant": ConstantRelaxation, "aitken": Aitken, "iqn_ils": IQNILS}


def make_acceleration(kind: str, **params) -> Acceleration:
    """The acceleration of a case file's kind ("constant", "aitken", "iqn_ils") with its parameters.
    `omega` is accepted for every kind (the case file's [coupling.acceleration] omega): the relaxation factor of
    "constant", the initial one of "aitken" and "iqn_ils"."""
    if kind not in _KINDS:
        raise ValueError(f"unknown acceleration kind {kind!r} (choose {', '.join(map(repr, _KINDS))})")
    cls = _KINDS[kind]
    params = dict(params)
    if "omega" in params and cls is not ConstantRelaxation:
        if "initial_omega" in params:
            raise ValueError(f"give either omega or initial_omega for {kind!r}, not both")
        params["initial_omega"] = params.pop("omega")
    allowed = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ValueError(f"unknown parameter(s) {', '.join(unknown)} for acceleration {kind!r} "
                         f"(allowed: {', '.join(allowed)})")
    missing = [p for p, s in inspect.signature(cls.__init__).parameters.items()
               if p != "self" and s.default is inspect.Parameter.empty and p not in params]
    if missing:
        raise ValueError(f"acceleration {kind!r} needs {', '.join(missing)}")
    return cls(**params)
