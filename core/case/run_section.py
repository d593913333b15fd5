"""The run's own sections of a case: [case] (name, end time, gravity, fidelity, the energy guards), [numerics]
and [output]."""
from typing import Annotated, Literal

from pydantic import Field

from .types import Name, PositiveFloat, Strict, Vec2


class CaseInfo(Strict):
    name: Name
    description: str = ""
    end_time: PositiveFloat
    gravity: Vec2 = (0.0, 0.0)
    # the named settings the case runs with: "standard" as written, or its [fidelity.draft] / [fidelity.fine]
    # table applied (sphfsi --fidelity; --set still wins)
    fidelity: Literal["draft", "standard", "fine"] = "standard"
    # the energy guard (core/energy.py): a run whose mechanical energy rises above its initial value plus the work
    # put in by more than this fraction of its energy scale (1/2 M U^2 of the fluid at its speed scale, the solid's
    # initial and weight energy) stops as unstable; well above the largest rise of the shipped cases (the coarse
    # gate's explicit coupling, 0.059 by 0.26 s; the others below 2e-4)
    energy_tolerance: Annotated[float, Field(gt=0.0, le=100.0)] = 0.1
    # the interface's own balance (core/energy.py): the work the fluid and the structure did on each other must
    # cancel; a coupled run whose two sides' interface work sums to more than this fraction of its energy scale
    # stops, even where dissipation elsewhere hides the gain from energy_tolerance. Measured on sound runs: the
    # gate 1.9e-4, the baffle 6e-5, the plate under a water column 5e-6; the plate's growing mode 2.8e-3 when
    # the total rise stopped it
    interface_energy_tolerance: Annotated[float, Field(gt=0.0, le=100.0)] = 1e-3


class Numerics(Strict):
    dx: PositiveFloat
    h_over_dx: Annotated[float, Field(gt=1.0, le=2.0)] = 1.2

    @property
    def h(self) -> float:
        """The smoothing length of particles spaced dx: the fluid's (the solid's is Case.solid_h)."""
        return self.h_over_dx * self.dx


# The most intervals (of frames, probe rows or checkpoints) a run may count to its end time: the run's clock puts
# its instants at k * interval in double precision (16 digits) and a participant ends an advance within 1e-12 of
# its target, so below end_time / 1e9 time no longer advances reliably between instants (output.interval = 1e-300
# wrote frames while time stood still). A pure range of the case's own keys; how many frames and probe rows are too
# many to write, and what this machine can hold, is the start-up estimate's to say (app/sanity.py).
MAX_INTERVALS = 1e9


class Output(Strict):
    interval: PositiveFloat
    probe_interval: PositiveFloat | None = None  # default: interval / 20
    progress_interval: PositiveFloat = 2.0  # wall-clock seconds between progress lines
    checkpoint_interval: PositiveFloat | None = None  # simulated seconds between checkpoints; default: end_time / 20
