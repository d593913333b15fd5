"""The fixed-point iteration of one implicit coupling window, and the residual that ends it.

Per window the implicit scheme (coupling.Implicit) repeats, from saved participant states, the evaluation
x_tilde = H(x): the fluid is driven by the guess x, its loads drive the solid, the solid answers x_tilde. The
window has converged when the interface displacement the solid answers agrees with the one the fluid was given:

    residual = ||x_tilde - x|| / max(||x_tilde - x_ref||, 1e-12 sqrt(n))

relative to the displacement from the reference configuration x_ref (relative to the positions themselves it
would be tiny for any motion; the floor keeps a structure at rest, whose displacement is round-off, from
dividing by zero). Between evaluations an acceleration (acceleration.py) turns the history of (x, x_tilde) into
the next guess. This loop is the one the coupled runs use and the one the tests drive with known maps.
"""
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .acceleration import Acceleration


def displacement_residual(x, x_tilde, x_ref) -> float:
    """||x_tilde - x|| / max(||x_tilde - x_ref||, 1e-12 sqrt(n)), n the number of entries (module docstring)."""
    x_tilde = np.asarray(x_tilde, dtype=np.float64)
    scale = max(float(np.linalg.norm(x_tilde - x_ref)), 1e-12 * math.sqrt(x_tilde.size))
    return float(np.linalg.norm(x_tilde - x)) / scale


@dataclass
class WindowResult:
    answer: np.ndarray     # the last evaluation's answer H(x) (the accepted state of the window)
    iterations: int        # evaluations of H
    converged: bool
    residual: float        # of the last evaluation


def iterate_window(evaluate: Callable[[np.ndarray], np.ndarray], guess: np.ndarray, acceleration: Acceleration,
                   residual: Callable[[np.ndarray, np.ndarray], float], tolerance: float, max_iterations: int,
                   retry: Callable[[], None] = lambda: None,
                   independent: Callable[[], bool] = lambda: False) -> WindowResult:
    """Evaluate H from `guess` until residual(x, H(x)) <= tolerance or max_iterations evaluations; between two
    evaluations the acceleration proposes the next x and `retry()` puts the participants back at the window's
    start. The accelerated vector may hold more than the residual measures (the coupling iterates on positions
    and velocities, converged on positions). `independent()`, asked after an evaluation: True when its answer
    could not have been other for any x (nothing crossed the interface), so that no further evaluation can
    change it: the window has converged whatever the residual."""
    acceleration.start_window()
    x = guess
    for k in range(1, max_iterations + 1):
        answer = evaluate(x)
        r = residual(x, answer)
        converged = r <= tolerance or independent()
        if converged or k == max_iterations:
            return WindowResult(answer, k, converged, r)
        x = acceleration.update(x, answer)
        retry()
    raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
