"""When the coupling itself fails: diverging or unconverged coupling windows, told apart from a participant's
instability, with what was seen and what to change.

A partitioned coupling of a light structure with a dense fluid diverges by the added-mass instability: the
explicit scheme's interface force changes sign and grows every window, the implicit scheme's fixed-point
iteration grows its residual instead of shrinking it. Left alone, such a run stops a few windows later with a
participant's message ("fluid time step below dt_min", "solid det F <= 0") that names a symptom. These checks stop
it at the cause, or, when a participant fails first, say that the coupling was diverging.
"""
import numpy as np


class CouplingFailure(RuntimeError):
    """The coupled iteration cannot go on: it diverges, or a window did not converge and the case says stop. The
    message names the window, its time, what was seen and what to change; `time` is the window's start."""

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time


class ForceAlternation:
    """The explicit scheme's divergence test on the total interface force F_n of each window: diverging when
    F_n . F_{n-1} / |F_{n-1}|^2 < FACTOR for WINDOWS windows in a row (the force flips and grows every window).
    Measured: the gate's explicit coupling gives -11.8 and -93 in its 2nd and 3rd windows (then the fluid's step
    falls below dt_min); the explicit baffle, which runs stably, has two single windows below -2 in 280, never two
    in a row. The test is on the force vector, so a component at round-off beside the load the structure carries
    (the plate under a water column: x 1e-6 N/m against y 2e4 N/m) flips freely; and a total that is itself
    negligible against the loads the interface carries (a structure loaded evenly from both sides), below
    NEGLIGIBLE of their sum of magnitudes, is measured against that floor, so that round-off never stops a run."""
    FACTOR = -2.0
    WINDOWS = 2
    NEGLIGIBLE = 1e-6

    def __init__(self, remedy: str | None = None):
        self.remedy = remedy or explicit_remedy("dirichlet")    # what the message tells the user to change
        self.forces: list[np.ndarray] = []
        self.factors: list[float] = []

    def add(self, force, carried: float = 0.0) -> bool:
        """Record a window's total interface force (`carried`: the sum of the magnitudes of the loads it totals);
        True when the coupling diverges."""
        force = np.asarray(force, dtype=np.float64)
        if self.forces:
            before = self.forces[-1]
            norm2 = max(float(before @ before), (self.NEGLIGIBLE * float(carried)) ** 2)
            self.factors.append(float(force @ before) / norm2 if norm2 > 0.0 else 0.0)
        self.forces.append(force)
        del self.forces[:-(self.WINDOWS + 1)], self.factors[:-self.WINDOWS]
        return self.alternating(self.WINDOWS)

    def get_state(self) -> dict:
        return {"forces": [f.copy() for f in self.forces], "factors": list(self.factors)}

    def set_state(self, state: dict) -> None:
        self.forces = [np.array(f, dtype=np.float64) for f in state["forces"]]
        self.factors = [float(f) for f in state["factors"]]

    def alternating(self, windows: int = 1) -> bool:
        """The last `windows` windows each flipped and grew the force."""
        return len(self.factors) >= windows and all(f < self.FACTOR for f in self.factors[-windows:])

    def describe(self) -> str:
        """What was seen, on the force's largest component (the one that flips: the test is on the vector)."""
        k = int(np.argmax(np.abs(np.array(self.forces)).max(axis=0))) if self.forces else 0
        name = "xyz"[k] if k < 3 else str(k)
        forces = " -> ".join(f"{f[k]:.4g}" for f in self.forces)
        factors = ", ".join(f"x{f:.3g}" for f in self.factors)
        return (f"the interface force ({name}) went {forces} N/m over the last windows ({factors} per window): the "
                f"added-mass instability of a structure light against the fluid it moves; {self.remedy}")


def explicit_remedy(interface: str) -> str:
    """What to change when the explicit scheme diverges, for the fluid's interface condition in use."""
    if interface == "robin":
        return ('use coupling.scheme = "implicit" (the Robin interface iterated to convergence, or '
                'coupling.interface = "dirichlet" with IQN-ILS)')
    return ('use coupling.interface = "robin" (the structure\'s inertia taken into the fluid\'s pressure) or '
            'coupling.scheme = "implicit"')


def implicit_remedy(acceleration, interface: str = "dirichlet") -> str:
    """What to change when the implicit iteration diverges or does not converge, for the acceleration and the
    fluid's interface condition in use (the Robin interface iterates plainly, with no other acceleration)."""
    if interface == "robin":
        return ('shorten the coupling window (fluid.time_step.dt_max), raise coupling.max_iterations, or use '
                'coupling.interface = "dirichlet" (accelerated by IQN-ILS)')
    if acceleration.name == "constant":
        return (f"lower coupling.acceleration.omega (now {acceleration.omega:g}) or use coupling.acceleration.kind = "
                "\"aitken\" or \"iqn_ils\"")
    return ("shorten the coupling window (fluid.time_step.dt_max) or raise coupling.max_iterations; with IQN-ILS, "
            "coupling.acceleration.reuse_windows > 0 keeps the model of past windows")


GROWTH = 10.0   # an implicit window whose residual grew this much over its iterations diverges


def diverging(residuals: list[float]) -> bool:
    """An implicit window whose iterations made the residual GROWTH times larger and larger than the displacement
    itself: the fixed-point iteration diverges (the gate with constant relaxation, omega 0.5: 1 -> 5 956 over 30
    iterations). A window cut short by a small max_iterations (1 -> 1.1 in 2 iterations of IQN-ILS) does not
    qualify: it is only unconverged."""
    return len(residuals) >= 3 and residuals[-1] > GROWTH * residuals[0] and residuals[-1] > 1.0
