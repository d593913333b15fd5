"""The one interface through which the coupler sees a participant (solid or fluid), whatever carries the calls
(in-process object, ZeroMQ service, FMU). The coupler knows nothing of the physics behind it."""
from typing import Protocol

import numpy as np


class Participant(Protocol):
    kind: str  # "solid" or "fluid"

    def initialise(self) -> dict:
        """Build the participant from its case; returns a description: particle counts per set, time step."""

    def interface_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of the interface particles."""

    def set_interface_loads(self, forces: np.ndarray) -> None:
        """Forces [N per unit depth] on the interface particles, held until changed."""

    def advance(self, t: float) -> dict:
        """Advance to time t; returns step statistics of this advance."""

    def save(self) -> None:
        """Remember the current state (start of a coupling window)."""

    def restore(self) -> None:
        """Return to the state remembered by save()."""

    def probe_columns(self) -> list[str]:
        ...

    def probe_values(self) -> np.ndarray:
        ...

    def output_fields(self) -> dict[str, dict[str, np.ndarray]]:
        """Per particle set, the fields of an output frame."""

    def diagnostics(self) -> dict:
        """Scalars for the run log (energies, step counts)."""


class ParticipantFailure(RuntimeError):
    """A participant became unstable or otherwise cannot go on; the message says where and why, `time` is the
    simulated time of the failed state."""

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time
