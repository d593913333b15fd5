"""The run's energy account: the participants' mechanical energies and the work done on them, read at every output
instant, written to steps_energy.csv and watched by the energy guard.

A participant reports its energy as probe columns named ``energy_<kind>_<part>`` (they ride with its probe row, so
every transport carries them alike; the run splits them off probes.csv):

    kinetic, potential, strain, removed   energy it holds (removed: what particles that left the domain took)
    wall_work                             work prescribed motions (moving walls) have done on it since the start
    interface_work                        work the other participant has done on it across the interface

All J per metre of depth. A closed system's total can only fall (viscosity, damping, shifting's regularisation,
the projection's dissipation); it may rise only by the work put in by prescribed motions. ``EnergyAccount`` keeps
the balance: the drift is total - total(0) - wall work, and the rise is how far total - wall work stands above
the lowest it has been (a rise from any earlier instant is as impossible as one from the start, and a flow that
has dissipated much would hide an instability from a test against the start alone). Where the rise exceeds
`tolerance` times the run's energy scale the guard stops the run, naming where the energy came from since that
lowest instant: a participant's own steps (its energy change less the work done on it) or the interface (the work
the two sides did on each other does not cancel: the partitioned coupling created it). The interface's balance is
also watched on its own: where the two sides' interface work sums to more than `interface_tolerance` of the scale
since the start, at two output instants in a row, the run stops, even where dissipation elsewhere keeps the total
from rising.
"""
import math

PREFIX = "energy_"
HELD = ("kinetic", "potential", "strain", "removed")
WALL_WORK = "wall_work"
INTERFACE_WORK = "interface_work"


class EnergyGrowth(RuntimeError):
    """The run's mechanical energy rose beyond the work put in: an instability. `time` is when it was seen,
    `source` where most of the gain came from: a participant's kind, "interface", or None (not finite)."""

    def __init__(self, message: str, time: float, source: str | None = None):
        super().__init__(message)
        self.time = time
        self.source = source


def is_energy_column(name: str) -> bool:
    return name.startswith(PREFIX)


def split(columns: list[str]) -> tuple[list[int], list[int]]:
    """Indices of the probe row's ordinary columns and of its energy columns."""
    plain = [i for i, c in enumerate(columns) if not is_energy_column(c)]
    energy = [i for i, c in enumerate(columns) if is_energy_column(c)]
    return plain, energy


def _parse(column: str) -> tuple[str, str]:
    kind, _, part = column[len(PREFIX):].partition("_")
    return kind, part


class EnergyAccount:
    """The balance of a run's energy columns. `scale` [J/m]: the run's energy scale (the participants' own, e.g.
    1/2 M U^2 of the fluid at its speed scale), against which `tolerance` is a fraction; 0 where no participant
    gave one (the first row's held energy is taken then)."""

    def __init__(self, columns: list[str], scale: float, tolerance: float, interface_tolerance: float | None = None):
        self.columns = list(columns)
        self.interface_tolerance = interface_tolerance
        self.interface_over = 0     # consecutive rows whose interface balance exceeded its tolerance
        self.parts = [_parse(c) for c in self.columns]
        self.kinds = sorted({k for k, _ in self.parts}, key=lambda k: [kk for kk, _ in self.parts].index(k))
        self.scale = float(scale)
        self.tolerance = float(tolerance)
        self.first = None           # the first row's sums (the drift's reference)
        self.lowest = None          # the sums at the instant where total - wall work was lowest, and that value
        self.worst = -math.inf      # the largest rise / scale seen so far
        self.worst_time = None

    @property
    def header(self) -> list[str]:
        return ["t"] + [c[len(PREFIX):] for c in self.columns] + ["total", "wall_work", "interface_work", "drift",
                                                                   "drift_relative", "rise", "rise_relative"]

    def _sums(self, values):
        held = {k: 0.0 for k in self.kinds}
        wall = {k: 0.0 for k in self.kinds}
        interface = {k: 0.0 for k in self.kinds}
        for (kind, part), v in zip(self.parts, values):
            if part in HELD:
                held[kind] += v
            elif part == WALL_WORK:
                wall[kind] += v
            elif part == INTERFACE_WORK:
                interface[kind] += v
        return held, wall, interface

    def record(self, t: float, values) -> list[float]:
        """The energy log's row at time t (the header's columns); remembers the first row as the drift's reference
        and the lowest as the rise's."""
        values = [float(v) for v in values]
        sums = self._sums(values)
        held, wall, interface = sums
        if self.first is None:
            self.first = sums
            if not self.scale > 0.0:
                self.scale = max(abs(sum(held.values())), 1e-30)
        total = sum(held.values())
        wall_work = sum(wall.values())
        interface_work = sum(interface.values())
        drift = total - sum(self.first[0].values()) - wall_work
        net = total - wall_work
        if self.lowest is None or net < self.lowest[1] or not math.isfinite(net):
            self.lowest = (sums, net, t)
        rise = net - self.lowest[1]
        if rise / self.scale > self.worst:
            self.worst, self.worst_time = rise / self.scale, t
        return [t] + values + [total, wall_work, interface_work, drift, drift / self.scale, rise, rise / self.scale]

    def check(self, t: float, row: list[float]) -> None:
        """Raise EnergyGrowth where the row's rise exceeds the tolerance (or the energy is not finite), naming the
        source."""
        relative = row[-1]
        if not (relative > self.tolerance or not math.isfinite(row[-7])):
            self._check_interface(t, row)
            return
        held, wall, interface = self._sums(row[1:1 + len(self.columns)])
        (held0, wall0, interface0), _, t0 = self.lowest
        sources = {}   # short name -> (what it is, its gain since the lowest instant)
        for k in self.kinds:   # each participant's own gain: its energy change less the work done on it
            own = (held[k] - held0[k]) - (wall[k] - wall0[k]) - (interface[k] - interface0[k])
            sources[k] = (f"the {k}'s own steps", own)
        if len(self.kinds) > 1 and any(interface.values()):
            sources["interface"] = ("the fluid-structure interface (the work the two sides did on each other)",
                                    sum(interface.values()) - sum(interface0.values()))
        origin = max(sources, key=lambda name: sources[name][1])
        source = sources[origin][0]
        detail = ", ".join(f"{name} {gain / self.scale:+.3g}" for name, (_, gain) in sources.items())
        raise EnergyGrowth(f"the mechanical energy rose by {row[-2]:.4g} J/m from t = {t0:.6g} s to t = {t:.6g} s "
                           f"beyond the work put in ({relative:+.3g} of the run's energy scale {self.scale:.4g} J/m, "
                           f"above case.energy_tolerance = {self.tolerance:g}); most of it from {source} ({detail}): "
                           "the run is unstable", t, origin)

    def _check_interface(self, t: float, row: list[float]) -> None:
        """Raise EnergyGrowth where the work the two sides did on each other sums to more than the interface
        tolerance since the start: energy the coupling created, whatever the rest of the account did with it."""
        if self.interface_tolerance is None or len(self.kinds) < 2 or self.first is None:
            return
        _, _, interface = self._sums(row[1:1 + len(self.columns)])
        created = sum(interface.values()) - sum(self.first[2].values())
        if created / self.scale <= self.interface_tolerance:
            self.interface_over = 0
            return
        # held over two output instants: a one-row excursion of the first windows is left to the explicit scheme's
        # divergence test, which names the added-mass instability (coupler/divergence.py) a window later
        self.interface_over += 1
        if self.interface_over < 2:
            return
        sides = ", ".join(f"on the {k} {interface[k] - self.first[2][k]:+.4g} J/m" for k in self.kinds)
        raise EnergyGrowth(f"the fluid-structure interface created {created:.4g} J/m by t = {t:.6g} s: the work the "
                           f"two sides did on each other does not cancel ({sides}; {created / self.scale:+.3g} of the "
                           f"run's energy scale {self.scale:.4g} J/m, above case.interface_energy_tolerance = "
                           f"{self.interface_tolerance:g}): the run is unstable", t, "interface")

    def get_state(self) -> dict:
        """What a checkpoint keeps of the account (a resumed run measures its drift from the same start)."""
        def sums(s):
            return None if s is None else [dict(d) for d in s]
        return {"first": sums(self.first), "scale": self.scale,
                "lowest": None if self.lowest is None else [sums(self.lowest[0]), self.lowest[1], self.lowest[2]],
                "worst": self.worst if math.isfinite(self.worst) else None, "worst_time": self.worst_time,
                "interface_over": self.interface_over}

    def set_state(self, state: dict) -> None:
        def sums(s):
            return None if s is None else tuple({str(k): float(v) for k, v in d.items()} for d in s)
        self.first = sums(state.get("first"))
        lowest = state.get("lowest")
        self.lowest = None if lowest is None else (sums(lowest[0]), float(lowest[1]), float(lowest[2]))
        self.scale = float(state["scale"])
        self.worst = -math.inf if state.get("worst") is None else float(state["worst"])
        self.worst_time = state.get("worst_time")
        self.interface_over = int(state.get("interface_over", 0))

    def summary(self) -> dict:
        return {"scale": self.scale, "tolerance": self.tolerance,
                "largest_rise_relative": self.worst if math.isfinite(self.worst) else None, "at": self.worst_time}
