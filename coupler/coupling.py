"""Coupling schemes: how the run loop advances its participants to the next output time.

Each scheme works only through the participant contract (sphfsi.core.protocol.contract), whatever transport carries
the calls, and knows nothing of SPH:
- `Uncoupled`: one participant, or several independent ones: each advances on its own.
- `ExplicitStaggered` (METHOD section 5, Fig. 3): per coupling window (one fluid step, its length the fluid's
  stable step) the solid sends the interface kinematics, the fluid advances and returns the interface loads,
  the solid sub-cycles across the window with those loads. With the fluid's Robin interface
  (coupling.interface = "robin", the fluid's own wall condition: fluid_service/boundary.py robin_entries) the
  fluid takes the structure's inertia into its pressure, which removes the added-mass instability that makes this
  scheme diverge on a light structure; the coupler's exchange is the same.
- `Implicit`: per window, the same exchange repeated from saved states until the interface displacement the
  solid returns agrees with the one the fluid was given, to a relative tolerance; the next guess comes from a
  fixed-point acceleration (acceleration.py: constant relaxation, Aitken, IQN-ILS), in the one loop of
  iteration.py.
  The fluid receives the end-of-window positions x_{n+1} and the solid's mean velocity over the window's last
  half, u = (x_{n+1} - x_{n+1/2}) / (dt/2) (the solid advances to the window's middle, reports, then to its end).
  The fluid's wall condition makes its pressure answer the wall's velocity change over dt, i.e. the added-mass
  pressure rho d (u^{n+1} - u^n) / dt; which velocity it is given decides the stability of the coupled system:
  - the solid's instantaneous end-of-window velocity samples the gate's high-frequency modes (and the
    central-difference integrator's step-to-step alternation) once per window; on the coarse elastic gate solid
    speeds grew 0.02 -> 2-3 m/s between 0.065 and 0.075 s and the run broke down at 0.196 s;
  - the mean over the whole window, (x_{n+1} - x_n)/dt, filters those but lags half a window: for an interface
    particle of mass m and added mass mu m the discrete loop gives F_{n+1} = -mu / (2 + mu) F_n, a window-to-window
    alternation that barely decays when mu >> 1 (default gate: the interface force alternated -220 / +340 N/m
    around its 66 N/m mean at 0.14 s);
  - the mean over the last half gives F_{n+1} = -(mu/4) / (1 + 3 mu/4) F_n, at most 1/3, and still averages over
    many solid sub-steps.
"""
import math

import numpy as np

from sphfsi.core.protocol.contract import ParticipantFailure

from .acceleration import make_acceleration
from .divergence import CouplingFailure, ForceAlternation, diverging, explicit_remedy, implicit_remedy
from .iteration import displacement_residual, iterate_window


def _next_window_end(t, t_end, dt_max):
    """End of the next window: the span to t_end cut into equal windows no longer than dt_max (no sliver left
    before an output time)."""
    n = max(1, math.ceil((t_end - t) / dt_max - 1e-9))
    return t_end if n == 1 else t + (t_end - t) / n


def sample(participant, times) -> tuple[list, Exception | None]:
    """Advance `participant` through `times` in order, reading its probe values at each: ([(steps, values)] of
    the times it reached, the ParticipantFailure that stopped it or None). A participant that does this in one
    go (a service: one round trip for many times) is asked to."""
    sampled = getattr(participant, "advance_sampled", None)
    if sampled is not None:
        return sampled(times)
    results = []
    for t in times:
        try:
            steps = participant.advance(t)
        except ParticipantFailure as e:
            return results, e
        results.append((steps, participant.probe_values()))
    return results, None


def advance_through(participant, times) -> list:
    """Advance `participant` through `times` in order, reading its interface kinematics at each:
    [(steps, (positions, velocities))]. A participant that does this in one go (a service: one round trip) is
    asked to; the participant sees the same calls in the same order either way."""
    through = getattr(participant, "advance_through", None)
    if through is not None:
        return through(times)
    return [(participant.advance(t), participant.interface_kinematics()) for t in times]


class _Sampling:
    """advance_sampled(times, reached): advance through the instants `times` (probe and output instants), calling
    reached(t, steps, row) at each, `row` being the probe row then; a coupled scheme exchanges with its
    participants between instants anyway, so it advances and asks them one instant at a time."""

    instants_per_call = 1   # how many instants the run loop gives advance_sampled at most

    def row_columns(self) -> list[str]:
        """The probe row's columns: each participant's, then the scheme's own."""
        return [c for p in self.participants for c in p.probe_columns()] + self.probe_columns()

    def probe_row(self) -> list[float]:
        return [v for p in self.participants for v in p.probe_values()] + self.probe_values()

    def advance_sampled(self, times, reached) -> None:
        for t in times:
            steps = self.advance(t)
            reached(t, steps, self.probe_row())


class Uncoupled(_Sampling):
    name = "none"
    instants_per_call = 256

    def __init__(self, participants):
        self.participants = participants

    def advance(self, t_end: float) -> int:
        return sum(sum(p.advance(t_end).values()) for p in self.participants)

    def advance_sampled(self, times, reached) -> None:
        """Each participant on its own through all the instants (nothing couples them: the same numbers as
        instant by instant), so that a service is asked once for many rows; the rows up to the first instant
        one of them did not reach are given, then its failure raised."""
        times = list(times)
        done = []
        failure = None
        for p in self.participants:
            results, failure = sample(p, times)
            done.append(results)
            if failure is not None:
                times = times[:len(results)]   # the others need not go past it
                break
        for k, t in enumerate(times[:min(len(r) for r in done)]):
            row = [v for r in done for v in r[k][1]] + self.probe_values()
            reached(t, sum(sum(r[k][0].values()) for r in done), row)
        if failure is not None:
            raise failure

    def records(self) -> list[dict]:
        return []

    def warnings(self) -> list[str]:
        return []

    def summary(self) -> dict:
        return {}

    def description(self) -> dict:
        return {"scheme": "none (the participants advance on their own: no coupling is built)"}

    def get_state(self) -> dict:
        """The scheme's own state, for a checkpoint (the participants keep theirs): none here."""
        return {"scheme": self.name}

    def set_state(self, state: dict) -> None:
        _check_scheme(self, state)

    def probe_columns(self) -> list[str]:
        return []

    def probe_values(self) -> list[float]:
        return []


class _Coupled(_Sampling):
    def __init__(self, solid, fluid):
        self.solid, self.fluid = solid, fluid
        self.participants = [solid, fluid]
        self.t = 0.0
        self.windows = 0
        self._records = []
        self._warnings = []
        self.iterations = 0          # evaluations over all windows
        self.not_converged = 0       # windows that ended at max_iterations above the tolerance
        self.last_iterations = 0
        self.last_residual = 0.0

    def advance(self, t_end: float) -> int:
        steps = 0
        while self.t < t_end - 1e-12 * max(1.0, t_end):
            # the fluid's stable step bounds the window; the last windows before t_end are evened out
            t_next = _next_window_end(self.t, t_end, self.fluid.time_step())
            steps += self.window(t_next)
            self.t = t_next
            self.windows += 1
        return steps

    def records(self) -> list[dict]:
        out, self._records = self._records, []
        return out

    def warnings(self) -> list[str]:
        """Lines for the user since the last call (windows that did not converge)."""
        out, self._warnings = self._warnings, []
        return out

    def description(self) -> dict:
        """What was built, for run.json and check."""
        return {"scheme": self.name}

    def summary(self) -> dict:
        """For run.json: windows, iterations, windows that did not converge."""
        return {"scheme": self.name, "windows": self.windows, "iterations": self.iterations,
                "mean_iterations": self.iterations / self.windows if self.windows else 0.0,
                "not_converged": self.not_converged}

    def get_state(self) -> dict:
        """The coupler's state at a window's end, for a checkpoint: time, windows, counts, the last window's
        answers (the probe columns), and what each scheme adds (state_extra). The fluid's stable step, which sets the
        next window, is the fluid's own state."""
        last_loads = getattr(self, "last_loads", None)
        return {"scheme": self.name, "t": self.t, "windows": self.windows, "iterations": self.iterations,
                "not_converged": self.not_converged, "last_unconverged": getattr(self, "_last_unconverged", None),
                "last_iterations": self.last_iterations, "last_residual": self.last_residual,
                "last_loads": _array(last_loads), **self.state_extra()}

    def set_state(self, state: dict) -> None:
        _check_scheme(self, state)
        self.t, self.windows, self.iterations = float(state["t"]), int(state["windows"]), int(state["iterations"])
        self.not_converged = int(state["not_converged"])
        if state["last_unconverged"] is not None:
            self._last_unconverged = float(state["last_unconverged"])
        self.last_iterations, self.last_residual = state["last_iterations"], state["last_residual"]
        if state["last_loads"] is not None:
            self.last_loads = _array(state["last_loads"])
        self.set_state_extra(state)

    def state_extra(self) -> dict:
        return {}

    def set_state_extra(self, state: dict) -> None:
        pass

    def probe_columns(self) -> list[str]:
        return ["coupling_iterations", "coupling_residual", "interface_force_x", "interface_force_y"]

    def probe_values(self) -> list[float]:
        f = self.last_loads.sum(axis=0) if getattr(self, "last_loads", None) is not None else np.zeros(2)
        return [float(self.last_iterations), float(self.last_residual), float(f[0]), float(f[1])]


class ExplicitStaggered(_Coupled):
    name = "explicit"

    def __init__(self, solid, fluid, interface: str = "dirichlet"):
        super().__init__(solid, fluid)
        self.interface = interface    # the fluid's condition at the structure (a fluid setting: named in messages)
        self.force_history = ForceAlternation(explicit_remedy(interface))

    def description(self) -> dict:
        return {"scheme": self.name, "interface": self.interface}

    def remedy(self) -> str:
        """What to change when the coupling itself is found to make energy (the energy guard's interface source)."""
        return explicit_remedy(self.interface)

    def state_extra(self) -> dict:
        return {"force_history": self.force_history.get_state()}

    def set_state_extra(self, state: dict) -> None:
        self.force_history.set_state(state["force_history"])

    def window(self, t_next: float) -> int:
        try:
            return self._window(t_next)
        except ParticipantFailure as e:
            if self.force_history.alternating():   # the coupling was diverging: that is the cause
                raise CouplingFailure(f"explicit coupling was diverging before window {self.windows + 1}: "
                                      f"{self.force_history.describe()}; then {e}", e.time) from e
            raise

    def _window(self, t_next: float) -> int:
        x, v = self.solid.interface_kinematics()
        self.fluid.set_interface_kinematics(x, v)
        steps = sum(self.fluid.advance(t_next).values())
        loads = self.fluid.interface_loads()
        loads = np.asarray(loads)
        if self.force_history.add(loads.sum(axis=0), float(np.linalg.norm(loads, axis=-1).sum())):
            raise CouplingFailure(f"explicit coupling diverges in window {self.windows + 1} (t = {self.t:.6g} s): "
                                  f"{self.force_history.describe()}", self.t)
        self.solid.set_interface_loads(loads)
        steps += sum(self.solid.advance(t_next).values())
        self.iterations += 1
        self.last_loads = loads
        self.last_iterations, self.last_residual = 1, 0.0
        self._records.append({"window": self.windows + 1, "t": t_next, "iterations": 1, "residual": 0.0,
                              "force_x": float(self.last_loads[:, 0].sum()),
                              "force_y": float(self.last_loads[:, 1].sum())})
        return steps


class Implicit(_Coupled):
    name = "implicit"

    def __init__(self, solid, fluid, acceleration, tolerance: float, max_iterations: int,
                 on_not_converged: str = "warn", scaling: str = "none", predictor: str = "velocity",
                 interface: str = "dirichlet"):
        super().__init__(solid, fluid)
        self.interface = interface    # the fluid's condition at the structure (a fluid setting: named in messages)
        self.acceleration = acceleration
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.on_not_converged = on_not_converged
        self.scaling = scaling        # "window": the velocities accelerated times the window's length
        self.predictor = predictor    # "acceleration": the first guess to second order
        self._x0 = None
        self._u_last = None
        self._u_before = None         # the late velocity of the window before the last one
        self._dt_last = None          # the last window's length

    def remedy(self) -> str:
        """What to change when the coupling itself is found to make energy (the energy guard's interface source)."""
        return f"a tighter coupling.tolerance (now {self.tolerance:g}), or {implicit_remedy(self.acceleration, self.interface)}"

    def window(self, t_next: float) -> int:
        solid, fluid = self.solid, self.fluid
        solid.save()
        fluid.save()
        x_n, v_n = solid.interface_kinematics()
        if self._x0 is None:
            self._x0 = x_n.copy()
        dt = t_next - self.t
        t_mid = self.t + 0.5 * dt
        # first guess: the structure carried across the window with its late velocity of the last window (and
        # that velocity's change over the last two windows, to second order)
        u = v_n.copy() if self._u_last is None else self._u_last
        x = x_n + dt * u
        if self.predictor == "acceleration" and self._u_before is not None:
            # the late velocities are means over windows' last halves, i.e. at a quarter window before their ends
            a = (self._u_last - self._u_before) / self._dt_last
            lag = 0.25 * self._dt_last                   # u(t_n) = u_last + lag a
            x = x + (dt * lag + 0.5 * dt * dt) * a
            u = u + (lag + 0.75 * dt) * a                # the new window's late velocity
        # the iteration's vector: interface positions, then velocities (the fluid needs both; times the window's
        # length with scaling "window"); converged on the positions (iteration.displacement_residual)
        shape, n = x.shape, x.size
        scale = dt if self.scaling == "window" else 1.0
        steps = 0
        loads = None

        def evaluate(z):
            nonlocal steps, loads
            fluid.set_interface_kinematics(z[:n].reshape(shape), (z[n:] / scale).reshape(shape))
            steps += sum(fluid.advance(t_next).values())
            loads = fluid.interface_loads()
            solid.set_interface_loads(loads)
            (mid_steps, (x_mid, _)), (end_steps, (x_t, _)) = advance_through(solid, [t_mid, t_next])
            steps += sum(mid_steps.values()) + sum(end_steps.values())
            u_t = (x_t - x_mid) / (t_next - t_mid)      # the late-window velocity (module docstring)
            return np.concatenate([x_t.ravel(), scale * u_t.ravel()])

        def retry():
            solid.restore()
            fluid.restore()

        x_ref = self._x0.ravel()
        residuals = []

        def residual(z, z_t):
            residuals.append(displacement_residual(z[:n], z_t[:n], x_ref))
            return residuals[-1]

        def dry():
            # no load crossed the interface: the solid moved on its own, and the fluid, which exerted none on the
            # guessed interface, saw no structure; a second evaluation would give the same answer
            return not np.any(loads)

        try:
            result = iterate_window(evaluate, np.concatenate([x.ravel(), scale * u.ravel()]), self.acceleration,
                                    residual, self.tolerance, self.max_iterations, retry, independent=dry)
        except ParticipantFailure as e:
            if len(residuals) >= 2 and residuals[-1] > residuals[0]:   # the iteration was diverging: the cause
                raise CouplingFailure(f"implicit coupling was diverging in window {self.windows + 1} "
                                      f"(t = {self.t:.6g} s): {self._residuals(residuals)}; "
                                      f"{implicit_remedy(self.acceleration, self.interface)}; then {e}", e.time) from e
            if residuals and residuals[-1] > self.tolerance:
                # it failed on an interface the iteration made up from an answer still far off: the coupling
                # is the cause (a light structure's first answer throws the next guess wide)
                raise CouplingFailure(f"implicit coupling had not converged in window {self.windows + 1} "
                                      f"(t = {self.t:.6g} s) when a participant failed on its guess of iteration "
                                      f"{len(residuals) + 1}: {self._residuals(residuals)}; "
                                      f"{implicit_remedy(self.acceleration, self.interface)}; then {e}", e.time) from e
            if self.not_converged:   # windows accepted above the tolerance may have led here: say so
                raise CouplingFailure(f"{e} (after {self.not_converged} coupling window(s) that did not converge, "
                                      f"the last at t = {self._last_unconverged:.6g} s: "
                                      f"{implicit_remedy(self.acceleration, self.interface)})", e.time) from e
            raise
        self.iterations += result.iterations
        if not result.converged:
            self._not_converged(residuals)
        self._u_before, self._dt_last = self._u_last, dt
        self._u_last = result.answer[n:].reshape(shape) / scale
        self.last_loads = np.asarray(loads)
        self.last_iterations, self.last_residual = result.iterations, result.residual
        self._records.append({"window": self.windows + 1, "t": t_next, "iterations": result.iterations,
                              "residual": result.residual, "converged": int(result.converged),
                              "first_residual": residuals[0],   # how far the first guess was off
                              "force_x": float(self.last_loads[:, 0].sum()),
                              "force_y": float(self.last_loads[:, 1].sum())})
        return steps


    def state_extra(self) -> dict:
        return {"x0": _array(self._x0), "u_last": _array(self._u_last), "u_before": _array(self._u_before),
                "dt_last": self._dt_last, "acceleration": self.acceleration.get_state(),
                "acceleration_kind": self.acceleration.name}

    def set_state_extra(self, state: dict) -> None:
        if state["acceleration_kind"] != self.acceleration.name:
            raise ValueError(f"coupler state: of a {state['acceleration_kind']} acceleration, this coupling has "
                             f"{self.acceleration.name}")
        self._x0, self._u_last = _array(state["x0"]), _array(state["u_last"])
        self._u_before, self._dt_last = _array(state["u_before"]), state["dt_last"]
        self.acceleration.set_state(state["acceleration"])

    def description(self) -> dict:
        a = self.acceleration
        acceleration = {"kind": a.name, **{k: getattr(a, k) for k in ("omega", "initial_omega", "reuse_windows")
                                          if hasattr(a, k)}}
        return {"scheme": self.name, "acceleration": acceleration, "tolerance": self.tolerance,
                "max_iterations": self.max_iterations, "on_not_converged": self.on_not_converged,
                "scaling": self.scaling, "predictor": self.predictor, "interface": self.interface}

    def _residuals(self, residuals: list[float]) -> str:
        if len(residuals) == 1:
            return (f"the interface residual was {residuals[0]:.3g} after the first iteration of "
                    f"{self.acceleration.name} (tolerance {self.tolerance:g})")
        return (f"the interface residual went {residuals[0]:.3g} -> {residuals[-1]:.3g} over {len(residuals)} "
                f"iterations of {self.acceleration.name} (tolerance {self.tolerance:g})")

    def _not_converged(self, residuals: list[float]) -> None:
        """A window that ended at max_iterations: diverging (stop), or short of the tolerance (warn, or stop if the
        case says so)."""
        where = f"window {self.windows + 1} (t = {self.t:.6g} s)"
        if diverging(residuals):
            raise CouplingFailure(f"implicit coupling diverges in {where}: {self._residuals(residuals)}; "
                                  f"{implicit_remedy(self.acceleration, self.interface)}", self.t)
        self.not_converged += 1
        self._last_unconverged = self.t
        message = (f"coupling {where} did not converge: residual {residuals[-1]:.3g} after {len(residuals)} "
                   f"iterations (tolerance {self.tolerance:g})")
        if self.on_not_converged == "stop":
            raise CouplingFailure(f"{message}; raise coupling.max_iterations, loosen coupling.tolerance, or set "
                                  "coupling.on_not_converged = \"warn\" to go on", self.t)
        self._warnings.append(message)


def _array(a):
    """A float64 copy of a kept vector (None stays None)."""
    return None if a is None else np.array(a, dtype=np.float64)


def _check_scheme(scheme, state: dict) -> None:
    if not isinstance(state, dict) or state.get("scheme") != scheme.name:
        what = state.get("scheme") if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"coupler state: of the scheme {what!r}, this run's is {scheme.name!r}")


def make_scheme(case, participants):
    """The scheme the scene needs: coupled when it has both a solid and a fluid."""
    kinds = {p.kind: p for p in participants}
    if not case.coupled:
        return Uncoupled(participants)
    solid, fluid = kinds["solid"], kinds["fluid"]
    if solid.interface_size() != fluid.interface_size():
        raise RuntimeError(f"interface mismatch: the solid has {solid.interface_size()} interface particles, "
                           f"the fluid {fluid.interface_size()}")
    c = case.coupling_settings
    if c.scheme == "explicit":
        return ExplicitStaggered(solid, fluid, c.interface)
    a = c.acceleration
    params = {"reuse_windows": a.reuse_windows} if a.kind == "iqn_ils" else {}
    return Implicit(solid, fluid, make_acceleration(a.kind, omega=a.omega, **params), c.tolerance,
                    c.max_iterations, c.on_not_converged, scaling=a.scaling, predictor=c.predictor,
                    interface=c.interface)
