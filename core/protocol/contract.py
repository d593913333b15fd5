"""The participant contract: every operation the coupling calls on a participant, declared once.

A participant is one side of the partitioned coupling (the solid or the fluid). The coupler (sphfsi.coupler) sees
it only through the operations declared here, whatever carries the calls: the participant object in the coupler's
process, a service over ZeroMQ (the client sphfsi.coupler.remote, the wire format wire.py, the service loop
service.py) or the solid's FMU (sphfsi.coupler.fmu_participant). The coupler knows nothing of the physics behind.

    Participant   what every participant offers (a solid-only or a fluid-only scene uses only these)
    SolidSide     and the structure's side of the interface: kinematics out, loads in
    FluidSide     and the fluid's side: kinematics in, loads out, its stable time step (the coupling window)
    Reporting     optional extras: a status for the progress line, per-step records for the run's step log

OPERATIONS, read off these classes (one entry per method: its arguments' names and kinds, what it answers,
whether it changes the participant's state, whether it may compute for long), is what the wire protocol, the
service's argument checks, the remote client's forwarders and the call timing are built from: an operation
added here exists on every transport. `points` is the one check of the (n, 2) arrays that cross the interface.
"""
import inspect
import typing
from dataclasses import dataclass
from typing import Annotated, Protocol

import numpy as np

# an (n, 2) float64 array: one row [x, y] per interface particle
Points = Annotated[np.ndarray, "(n, 2) float64"]
Kinematics = tuple[Points, Points]   # (positions [m], velocities [m/s])
# a participant's whole state: a map of arrays, numbers, strings, bytes, None, lists and maps (what the wire and
# the checkpoint files carry); only the participant that made it looks inside
State = Annotated[dict, "participant state"]

KINDS = ("solid", "fluid")   # the participants a scene can declare, in the coupler's order


class ParticipantFailure(RuntimeError):
    """A participant became unstable or otherwise cannot go on; the message says where and why, `time` is the
    simulated time of the failed state."""

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time


class CallOutOfOrder(ValueError):
    """A participant operation called in a state that does not allow it (restore before any save)."""


def check_forward(t: float, now: float, who: str) -> None:
    """An advance goes forward (or stays: a no-op): one to an earlier time than the participant's is a call out of
    order, whoever sent it (the coupler rewinds with restore or set_state, never with advance)."""
    if t < now - 1e-9 * max(abs(now), 1e-6):
        raise CallOutOfOrder(f"advance to t = {t:.9g} s: the {who} is at t = {now:.9g} s already; advance only goes "
                             f"forward (restore or set_state go back)")


class BadValues(ValueError):
    """Well-formed numbers that no participant can take: complex or non-finite."""


def points(value, what: str, count: int | None = None) -> np.ndarray:
    """`value` as an (n, 2) float64 array, with n = `count` when given. Raises ValueError naming `what` (e.g.
    "interface loads"): not real numbers, not finite, or not (n, 2) (a malformed argument), or n other than the
    interface's. Complex values are refused rather than cast (the cast drops the imaginary part silently)."""
    try:
        raw = np.asarray(value)
        if np.iscomplexobj(raw):
            raise BadValues(f"{what}: complex values; expected real numbers")
        a = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError) as e:
        if isinstance(e, BadValues):
            raise
        raise ValueError(f"{what}: expected an (n, 2) array of numbers, got {type(value).__name__}") from None
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{what}: expected an (n, 2) array, got shape {a.shape}")
    if not np.isfinite(a).all():
        bad = int(np.argwhere(~np.isfinite(a))[0][0])
        raise BadValues(f"{what}: non-finite value in row {bad} ({a[bad].tolist()})")
    if count is not None and a.shape[0] != count:
        raise ValueError(f"{what} have shape {a.shape}, the interface has {count} particles (expected ({count}, 2))")
    return a


def state_of(state, expected_format: str, who: str) -> dict:
    """`state` if it is a state map of `expected_format` (its "format" entry: every participant's get_state()
    says whose it is), else ValueError naming what it is and what was expected."""
    if not isinstance(state, dict) or state.get("format") != expected_format:
        what = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"not a state of {who} ({what!r}, expected {expected_format!r})")
    return state


def same_form(reference, value, what: str, resizable: tuple[str, ...] = (), free: tuple[str, ...] = (),
              _resized: bool = False) -> None:
    """Raise ValueError naming the first place where `value` (a state from set_state's argument) differs in form
    from `reference` (the participant's own get_state()): other keys, types, array dtypes, ranks or shapes. Arrays
    under a key in `resizable` may differ in their first dimension (particles removed); under a key in `free`
    any map is taken (a log of the last step, whose keys vary); None on either side matches anything (a value not
    yet set). Lists and tuples are alike (a tuple travels as a list). The values themselves are not judged."""
    if reference is None or value is None:
        return
    if isinstance(reference, dict):
        if not isinstance(value, dict) or set(value) != set(reference):
            got = sorted(map(str, value)) if isinstance(value, dict) else type(value).__name__
            raise ValueError(f"{what}: expected the keys {sorted(map(str, reference))}, got {got}")
        for key, ref in reference.items():
            if key in free:
                if not isinstance(value[key], dict):
                    raise ValueError(f"{what}.{key}: expected a map, got {type(value[key]).__name__}")
                continue
            same_form(ref, value[key], f"{what}.{key}", resizable, free, _resized or key in resizable)
    elif isinstance(reference, (list, tuple)):
        if not isinstance(value, (list, tuple)) or len(value) != len(reference):
            raise ValueError(f"{what}: expected a list of {len(reference)}, got {type(value).__name__}")
        for k, (ref, v) in enumerate(zip(reference, value)):
            same_form(ref, v, f"{what}[{k}]", resizable, free, _resized)
    elif isinstance(reference, np.ndarray):
        if not isinstance(value, np.ndarray) or value.dtype != reference.dtype or value.ndim != reference.ndim:
            got = f"{value.dtype} of rank {value.ndim}" if isinstance(value, np.ndarray) else type(value).__name__
            raise ValueError(f"{what}: expected a {reference.dtype} array of rank {reference.ndim}, got {got}")
        if value.shape[int(_resized):] != reference.shape[int(_resized):]:
            raise ValueError(f"{what}: expected shape {reference.shape}, got {value.shape}")
    elif isinstance(reference, (bool, np.bool_)) or isinstance(value, (bool, np.bool_)):
        if not (isinstance(reference, (bool, np.bool_)) and isinstance(value, (bool, np.bool_))):
            raise ValueError(f"{what}: expected {type(reference).__name__}, got {type(value).__name__}")
    elif isinstance(reference, (int, np.integer)):
        if not isinstance(value, (int, np.integer)):
            raise ValueError(f"{what}: expected an integer, got {type(value).__name__}")
    elif isinstance(reference, (float, np.floating)):
        if not isinstance(value, (float, np.floating)):
            raise ValueError(f"{what}: expected a float, got {type(value).__name__}")
    elif type(value) is not type(reference):
        raise ValueError(f"{what}: expected {type(reference).__name__}, got {type(value).__name__}")


def operation(*, changes_state: bool = False, long_running: bool = False):
    """Marks a contract method: `changes_state` when the participant's answers may differ after it (so answers
    kept from before are stale), `long_running` when it may compute for long (no request timeout applies)."""
    def mark(fn):
        fn.changes_state = changes_state
        fn.long_running = long_running
        return fn
    return mark


class Participant(Protocol):
    kind: str   # one of KINDS

    @operation(changes_state=True, long_running=True)
    def initialise(self) -> dict:
        """Build the participant from its case; returns a description (particle counts per set, time step...)."""

    def interface_size(self) -> int:
        """Number of interface particles (0 for a participant without a partner)."""

    @operation(changes_state=True, long_running=True)
    def advance(self, t: float) -> dict:
        """Advance to time t; returns step counts of this advance."""

    def save(self) -> None:
        """Remember the current state (start of a coupling window)."""

    @operation(changes_state=True)
    def restore(self) -> None:
        """Return to the state remembered by save()."""

    def get_state(self) -> State:
        """The whole state (a checkpoint's part of this participant): enough for a participant built from the same
        case, in this process or another, to go on from it with the same numbers to the last bit."""

    @operation(changes_state=True)
    def set_state(self, state: State) -> float:
        """Take a state from get_state() (resuming from a checkpoint); returns the participant's simulated time
        now. A state of another form (another participant, case or resolution) is a ValueError."""

    def probe_columns(self) -> list[str]:
        """Names of this participant's probe columns."""

    def probe_values(self) -> list[float]:
        """The probe columns' values now."""

    def output_fields(self) -> dict:
        """Per particle set, the fields of an output frame: {set: {field: array}}."""

    def diagnostics(self) -> dict:
        """Scalars for the run log (energies, step counts)."""


class SolidSide(Participant, Protocol):
    def interface_kinematics(self) -> Kinematics:
        """Positions and velocities of the interface particles."""

    @operation(changes_state=True)
    def set_interface_loads(self, forces: Points) -> None:
        """Forces [N per metre of depth] on the interface particles, held until changed."""


class FluidSide(Participant, Protocol):
    @operation(changes_state=True)
    def set_interface_kinematics(self, positions: Points, velocities: Points) -> None:
        """Where the structure's interface particles are and how they move (held until changed)."""

    def interface_loads(self) -> Points:
        """Force [N per metre of depth] on each interface particle from the last step."""

    def time_step(self) -> float:
        """The next stable step [s]: the length of the coupling window."""


class Reporting(Protocol):
    def status(self) -> str:
        """A short state for the progress line."""

    def step_records(self) -> list[dict]:
        """Per-step records since the last call, for the run's step log."""


@dataclass(frozen=True)
class Operation:
    """One participant operation as the transports see it."""
    name: str
    args: tuple[tuple[str, str], ...]   # (name, kind): kind "number", "points" or "state"
    answer: str                         # "nothing", "number", "points", "kinematics" or "value"
    changes_state: bool
    long_running: bool
    side: str                           # the Protocol declaring it: "Participant", "SolidSide", ...


_ARG_KINDS = {float: "number", Points: "points", State: "state"}
_ANSWERS = {type(None): "nothing", float: "number", Points: "points", Kinematics: "kinematics"}


def _operations(protocol) -> list[Operation]:
    ops = []
    for name, fn in vars(protocol).items():
        if name.startswith("_") or not inspect.isfunction(fn):
            continue
        hints = typing.get_type_hints(fn, include_extras=True)
        params = [p for p in inspect.signature(fn).parameters if p != "self"]
        args = tuple((p, _ARG_KINDS[hints[p]]) for p in params)
        ops.append(Operation(name, args, _ANSWERS.get(hints["return"], "value"),
                             getattr(fn, "changes_state", False), getattr(fn, "long_running", False),
                             protocol.__name__))
    return ops


SIDES = {"Participant": Participant, "SolidSide": SolidSide, "FluidSide": FluidSide, "Reporting": Reporting}
OPERATIONS: dict[str, Operation] = {op.name: op for side in SIDES.values() for op in _operations(side)}


def offers(participant, op: str) -> bool:
    """Whether `participant` has operation `op`: a transport's client answers itself (its `offers(op)`: what the
    participant behind it named), an in-process participant (object or class) by defining the method."""
    asks = getattr(participant, "offers", None)
    if callable(asks) and not isinstance(participant, type):
        return bool(asks(op))
    return callable(getattr(participant, op, None))


def offered_operations(participant) -> list[str]:
    """The operations a participant (object or class) has, in the contract's order."""
    return [op for op in OPERATIONS if offers(participant, op)]


def missing_operations(participant, side) -> list[str]:
    """The operations of `side` (a Protocol above, with those it extends) that a participant lacks."""
    return [op.name for op in OPERATIONS.values()
            if SIDES[op.side] in side.__mro__ and not offers(participant, op.name)]
