"""A kit for users' integration tests of one participant (sphfsi.testing; the pytest plugin is testing_plugin.py).

    from sphfsi.testing import solid_service, GivenLoads, drive_solid, assert_probes_close

    with solid_service("cases/elastic_gate.toml") as solid:        # a solid service process, initialised
        solid.set_interface_loads(np.zeros((solid.interface_size(), 2)))
        solid.advance(1e-3)
        x, v = solid.interface_kinematics()
    # shut down on leaving the block, also when the test fails (and it cannot outlive the test process)

    trace = drive_solid(solid, GivenLoads(np.full((n, 2), 10.0)), until=0.01, window=1e-4)
    trace = drive_fluid(fluid, PrescribedMotion.rigid(interface_positions(case), velocity=(0.1, 0.0)), until=0.01)
    assert_probes_close(run, "tip_x", (t_ref, x_ref), tolerance=1e-3)

Services: `solid_service(case)` / `fluid_service(case)` (a case file path or sphfsi.load_case's result, with
`overrides` as sphfsi.load_case takes them) start `python -m sphfsi.<kind>_service` on a free loopback port with
CurveZMQ keys of their own, as `sphfsi run` does, and give a ServiceClient: the participant's operations
(docs/protocol.md; those of its side only), its initialise() answer as `.info`, its `.pid` and `.endpoint`.

Scripted partners, so that one participant is tested against known input: GivenLoads (forces on the solid's
interface particles, constant or a function of time) for the solid alone; PrescribedMotion (where the
structure's interface particles are and how fast they move, as functions of time) for the fluid alone.
drive_solid / drive_fluid run them window by window the way the explicit coupling scheme does and return a
Trace of what came back (arrays per window).

Probes: compare_probes(run, column, reference, tolerance) measures a run's probe column against a reference
curve (two arrays, or a CSV file of two columns), assert_probes_close raises AssertionError saying where it is
farthest off.
"""
import csv
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sphfsi.core.case import CaseError
from sphfsi.core.protocol.contract import KINDS, ParticipantFailure
from sphfsi.coupler.remote import RemoteError

from .api import LoadedCase, Run, load_case, open_run

# What a client's call raises when the service refuses it (its `code` names why: not_initialised, bad_message,
# out_of_order, ...); a participant that fails (goes unstable) raises ParticipantFailure; bad values, CaseError.
ServiceError = RemoteError


class ServiceClient:
    """A participant served by a service process, through its operations (docs/protocol.md): for a solid
    interface_size, interface_kinematics, set_interface_loads, advance, save, restore, get_state, set_state,
    probe_columns, probe_values, output_fields, diagnostics; for a fluid set_interface_kinematics,
    interface_loads and time_step in place of the solid's three. `info` is what its initialise() answered."""

    def __init__(self, remote, handle, info: dict | None):
        self._remote = remote
        self.kind = remote.kind
        self.endpoint = remote.endpoint
        self.pid = handle.process.pid
        self.info = info
        # what the service offers (its handshake); initialise is the method below, which keeps its answer
        self.operations = tuple(op for op in remote.capabilities if op != "initialise")

    def initialise(self) -> dict:
        """Build the participant from the case (again: a fresh start); its answer is kept as `info`."""
        self.info = self._remote.initialise()
        return self.info

    def __getattr__(self, name):
        if name in object.__getattribute__(self, "operations"):
            return getattr(self._remote, name)
        raise AttributeError(f"a {self.kind} service has no operation {name!r} (it has: {', '.join(self.operations)})")

    def __dir__(self):
        return [*super().__dir__(), *self.operations]

    def __repr__(self):
        return f"ServiceClient({self.kind!r}, endpoint={self.endpoint!r}, pid={self.pid})"


def _loaded(case, overrides) -> LoadedCase:
    if isinstance(case, LoadedCase):
        return case.with_overrides(overrides) if overrides else case
    return load_case(case, overrides)


@contextmanager
def service(kind: str, case, overrides=None, *, initialise: bool = True, start_timeout: float = 60.0,
            timeout: float = 60.0, log=None):
    """A `kind` ("solid" or "fluid") service for `case` (module docstring), yielded as a ServiceClient,
    initialised (built from the case) unless `initialise` is False (then `client.initialise()` does it: for
    testing what a call before it gets); shut down when the block ends, however it ends. `log`: a file for the service's
    own output (default: inherited)."""
    from sphfsi.coupler.launcher import ServiceGroup
    if kind not in KINDS:
        raise CaseError(f"service kind {kind!r}: choose one of {', '.join(KINDS)}")
    loaded = _loaded(case, overrides)
    if getattr(loaded.case, kind) is None:
        raise CaseError(f"{loaded.source}: the case has no [{kind}] section: there is no {kind} to serve")
    with ServiceGroup(start_timeout=start_timeout, timeout=timeout, log=log) as group:
        handle = group.launch(kind)
        remote = group.connect(handle, loaded.raw, loaded.source)
        info = remote.initialise() if initialise else None
        yield ServiceClient(remote, handle, info)


def solid_service(case, overrides=None, **options):
    """service("solid", case, overrides, **options)."""
    return service("solid", case, overrides, **options)


def fluid_service(case, overrides=None, **options):
    """service("fluid", case, overrides, **options)."""
    return service("fluid", case, overrides, **options)


# ------------------------------------------------------------------------------------------- scripted partners
def interface_positions(case, overrides=None) -> np.ndarray:
    """Reference positions [m] of the structure's interface particles of `case` (the numbering both
    participants use): where a PrescribedMotion starts."""
    from sphfsi.core.interface import interface_reference
    loaded = _loaded(case, overrides)
    if loaded.case.solid is None:
        raise CaseError(f"{loaded.source}: the case has no [solid]: it has no fluid-structure interface")
    return interface_reference(loaded.case)[0]


def _points(value, n: int, what: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape == (2,):
        a = np.broadcast_to(a, (n, 2))
    if a.shape != (n, 2) or not np.isfinite(a).all():
        raise ValueError(f"{what}: expected {n} finite (x, y) pairs (an ({n}, 2) array), got shape {a.shape}")
    return np.array(a)


class GivenLoads:
    """Forces [N per metre of depth] on the solid's interface particles: an (n, 2) array (or one (fx, fy) for
    every particle) held throughout, or a function of time giving one."""

    def __init__(self, loads):
        self.loads = loads

    def at(self, t: float, n: int) -> np.ndarray:
        value = self.loads(t) if callable(self.loads) else self.loads
        return _points(value, n, f"GivenLoads at t = {t:g} s")


class PrescribedMotion:
    """The structure's interface particles moved as given: displacement(t) -> (n, 2) [m] from `positions`, and
    velocity(t) -> (n, 2) [m/s] (default: the displacement's central difference)."""

    def __init__(self, positions, displacement, velocity=None):
        self.positions = np.array(positions, dtype=np.float64)
        self.displacement = displacement
        self.velocity = velocity

    @classmethod
    def rigid(cls, positions, velocity=(0.0, 0.0)) -> "PrescribedMotion":
        """All particles moving together with a constant velocity [m/s]."""
        v = np.asarray(velocity, dtype=np.float64)
        return cls(positions, lambda t: np.broadcast_to(v * t, (len(positions), 2)), lambda t: v)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.positions)
        x = self.positions + _points(self.displacement(t), n, f"PrescribedMotion displacement at t = {t:g} s")
        if self.velocity is not None:
            v = _points(self.velocity(t), n, f"PrescribedMotion velocity at t = {t:g} s")
        else:
            h = 1e-7
            v = (_points(self.displacement(t + h), n, "displacement") -
                 _points(self.displacement(max(t - h, 0.0)), n, "displacement")) / (t + h - max(t - h, 0.0))
        return x, v


@dataclass
class Trace:
    """What a driven participant gave back, one entry per window end: times `t` [s], `probes` {column: array},
    and for a solid the interface `positions` and `velocities` (windows x n x 2), for a fluid the interface
    `loads` (windows x n x 2)."""
    t: np.ndarray
    probes: dict = field(default_factory=dict)
    positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    loads: np.ndarray | None = None


def _probe_dict(columns, rows) -> dict:
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(columns))
    return {c: data[:, k] for k, c in enumerate(columns)}


def _windows(start: float, until: float, window: float) -> list[float]:
    if not window > 0 or not until > start:
        raise ValueError(f"window {window!r} must be positive and until {until!r} after the start {start:g} s")
    count = int(np.ceil((until - start) / window - 1e-9))
    return [min(start + (k + 1) * window, until) for k in range(count)]


def drive_solid(solid, loads: GivenLoads, until: float, window: float, start: float = 0.0) -> Trace:
    """Advance `solid` (a ServiceClient or any solid participant) from `start` to `until` in windows of `window`
    seconds, setting the given loads at the start of each (as the explicit scheme does); returns the interface
    kinematics and probe values at each window's end."""
    n = solid.interface_size()
    columns = solid.probe_columns()
    times, xs, vs, rows = [], [], [], []
    t = start
    for t_next in _windows(start, until, window):
        if n:
            solid.set_interface_loads(loads.at(t, n))
        solid.advance(t_next)
        x, v = solid.interface_kinematics() if n else (np.zeros((0, 2)), np.zeros((0, 2)))
        times.append(t_next)
        xs.append(np.asarray(x))
        vs.append(np.asarray(v))
        rows.append(solid.probe_values())
        t = t_next
    return Trace(np.array(times), _probe_dict(columns, rows), np.array(xs), np.array(vs))


def drive_fluid(fluid, motion: PrescribedMotion, until: float, window: float | None = None,
                start: float = 0.0) -> Trace:
    """Advance `fluid` (a ServiceClient or any fluid participant) from `start` to `until` with the structure
    where `motion` puts it: at each window's start the interface kinematics (as the explicit scheme sends them),
    then the step; windows of `window` seconds, or of the fluid's own stable step if None. Returns the interface
    loads and probe values at each window's end."""
    columns = fluid.probe_columns()
    times, loads, rows = [], [], []
    t = start
    if window is not None and not (np.isfinite(window) and window > 0):
        raise ValueError(f"window {window!r} must be positive and finite (or None: the fluid's own step)")
    while t < until * (1 - 1e-12):
        step = fluid.time_step() if window is None else window
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"the fluid's time step at t = {t:g} s is {step!r}: it cannot be driven on")
        t_next = min(t + step, until)
        fluid.set_interface_kinematics(*motion.at(t))
        fluid.advance(t_next)
        times.append(t_next)
        loads.append(np.asarray(fluid.interface_loads()))
        rows.append(fluid.probe_values())
        t = t_next
    return Trace(np.array(times), _probe_dict(columns, rows), loads=np.array(loads))


# ------------------------------------------------------------------------------------------------------ probes
@dataclass(frozen=True)
class ProbeComparison:
    """A probe column against a reference curve on the reference's times within the run: the largest
    deviation (absolute, or relative to the reference's largest magnitude), where it is, and whether it is
    within the tolerance."""
    column: str
    max_deviation: float
    at_time: float
    tolerance: float
    relative: bool
    compared: int

    @property
    def passed(self) -> bool:
        return self.max_deviation <= self.tolerance

    def __str__(self):
        kind = "relative " if self.relative else ""
        return (f"probe {self.column!r}: largest {kind}deviation {self.max_deviation:.4g} at t = {self.at_time:.6g} s "
                f"over {self.compared} reference points, tolerance {self.tolerance:g}: "
                f"{'within' if self.passed else 'OUTSIDE'}")


def _reference(reference) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(reference, (str, Path)):
        path = Path(reference)
        try:
            with open(path, newline="") as fh:
                rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
        except OSError as e:
            raise CaseError(f"reference {path}: cannot be read: {e.strerror or e}") from None
        try:
            values = [[float(v) for v in r[:2]] for r in rows if not _is_header(r)]
        except ValueError:
            raise CaseError(f"reference {path}: expected two numeric columns (t, value)") from None
        data = np.array(values, dtype=np.float64).reshape(-1, 2)
        t, y = data[:, 0], data[:, 1]
    else:
        t, y = (np.asarray(a, dtype=np.float64) for a in reference)
    if t.ndim != 1 or t.shape != y.shape or len(t) == 0 or not (np.isfinite(t).all() and np.isfinite(y).all()):
        raise CaseError("reference: expected two finite 1-D arrays (t, value) of one length")
    order = np.argsort(t, kind="stable")
    return t[order], y[order]


def _is_header(row) -> bool:
    try:
        float(row[0])
        return False
    except ValueError:
        return True


def compare_probes(run, column: str, reference, tolerance: float, *, relative: bool = False,
                   t_range: tuple[float, float] | None = None) -> ProbeComparison:
    """`run` (a Run, a run directory, a Trace or {column: array} with "t") column `column` interpolated onto the
    reference's times (within the run's span and `t_range`), against the reference (t, values): arrays or a CSV
    file of two columns (a header line is skipped)."""
    if not (isinstance(tolerance, (int, float)) and np.isfinite(tolerance) and tolerance >= 0):
        raise CaseError(f"tolerance {tolerance!r}: a finite number >= 0")
    if isinstance(run, Trace):
        probes = {"t": run.t, **run.probes}
    elif isinstance(run, dict):
        probes = run
    else:
        probes = (run if isinstance(run, Run) else open_run(run)).probes
    if column not in probes or "t" not in probes:
        raise CaseError(f"probe {column!r}: not in this run (its columns: {', '.join(c for c in probes if c != 't')})")
    t_run, y_run = np.asarray(probes["t"]), np.asarray(probes[column])
    t_ref, y_ref = _reference(reference)
    lo, hi = t_run[0], t_run[-1]
    if t_range is not None:
        lo, hi = max(lo, t_range[0]), min(hi, t_range[1])
    inside = (t_ref >= lo) & (t_ref <= hi)
    if not inside.any():
        raise CaseError(f"probe {column!r}: no reference point within the run's times {lo:g} .. {hi:g} s")
    deviation = np.abs(np.interp(t_ref[inside], t_run, y_run) - y_ref[inside])
    if relative:
        scale = np.abs(y_ref).max()
        if scale == 0.0:
            raise CaseError("a relative comparison needs a reference that is not zero everywhere")
        deviation = deviation / scale
    k = int(np.argmax(deviation))
    return ProbeComparison(column, float(deviation[k]), float(t_ref[inside][k]), float(tolerance), relative,
                           int(inside.sum()))


def assert_probes_close(run, column: str, reference, tolerance: float, **options) -> ProbeComparison:
    """compare_probes, raising AssertionError with its one line when the deviation is beyond the tolerance."""
    result = compare_probes(run, column, reference, tolerance, **options)
    if not result.passed:
        raise AssertionError(str(result))
    return result


__all__ = ["service", "solid_service", "fluid_service", "ServiceClient", "ServiceError", "ParticipantFailure",
           "GivenLoads", "PrescribedMotion", "interface_positions", "drive_solid", "drive_fluid", "Trace",
           "compare_probes", "assert_probes_close", "ProbeComparison"]
