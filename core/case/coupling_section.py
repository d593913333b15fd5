"""The [coupling] and [services] sections of a case: the coupling scheme, interface and acceleration, and where
the participants run."""
import re
from typing import Annotated, Literal

from pydantic import BeforeValidator, Field, model_validator

from .types import PositiveFloat, Strict


class CouplingAcceleration(Strict):
    """Fixed-point acceleration of the implicit scheme: constant under-relaxation, Aitken dynamic relaxation or
    IQN-ILS quasi-Newton. omega: the (initial) relaxation factor."""
    kind: Literal["constant", "aitken", "iqn_ils"] = "iqn_ils"
    omega: Annotated[float, Field(gt=0.0, le=1.0)] = 0.5
    # IQN-ILS columns of the last reuse_windows windows start each window with a model; with the velocities
    # scaled, 10 took the coarse gate from 3.41 to 2.25 iterations per window (benchmarks/implicit_coupling.py)
    reuse_windows: Annotated[int, Field(ge=0, le=100)] = 10
    # how the interface velocities enter the accelerated vector beside the positions: as they are ("none", m/s
    # beside m: the velocities' thousand-times larger numbers decide IQN-ILS's least squares) or times the window's
    # length ("window": both halves lengths of like size)
    scaling: Literal["none", "window"] = "window"


class Coupling(Strict):
    """Fluid-structure coupling (METHOD section 5). scheme = "explicit": serial staggered, per fluid step the
    solid sends kinematics, the fluid advances and returns loads, the solid sub-cycles across the step.
    scheme = "implicit": per fluid step, iterate until the relative interface residual is below tolerance."""
    scheme: Literal["explicit", "implicit"] = "explicit"
    tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = 1e-4
    max_iterations: Annotated[int, Field(ge=1, le=1000)] = 30
    # a window that reaches max_iterations above the tolerance: a warning line and a count in run.json ("warn"), or
    # the end of the run ("stop"). A diverging window (its residual grew past the displacement) always stops.
    on_not_converged: Literal["warn", "stop"] = "warn"
    # the implicit window's first guess of the interface: carried with the last window's late velocity
    # ("velocity"), or with its change over the last two windows too ("acceleration": second order)
    predictor: Literal["velocity", "acceleration"] = "velocity"
    acceleration: CouplingAcceleration = CouplingAcceleration()
    # the fluid's condition at the structure: its velocity as the solid gives it ("dirichlet"), or with the
    # structure's own inertia taken into the pressure ("robin", a Robin-Neumann interface: explicit scheme, the
    # structure ends the fluid's step at its given velocity plus its pressure force over its mass; implicit
    # scheme, at its given end-of-window velocity plus the change of that force from the one of the last
    # evaluation, which vanishes as the window converges: the same fixed point as "dirichlet")
    interface: Literal["dirichlet", "robin"] = "dirichlet"

    @model_validator(mode="after")
    def _robin_iterates_plainly(self):
        # the implicit Robin rows take the force of the last evaluation, which belongs to the solid's last answer:
        # only a next guess that is that answer keeps the pair together (IQN-ILS's mixed guesses made the coarse
        # gate diverge in its second window, benchmarks/implicit_coupling.py). Unset, the acceleration is that
        # plain iteration; set otherwise, it is refused.
        if self.scheme != "implicit" or self.interface != "robin":
            return self
        if "acceleration" not in self.model_fields_set:
            self.acceleration = CouplingAcceleration(kind="constant", omega=1.0)
        elif (self.acceleration.kind, self.acceleration.omega) != ("constant", 1.0):
            raise ValueError(
                'the implicit scheme with interface = "robin" iterates plainly (each guess the solid\'s last '
                'answer, whose force the Robin rows take in): set coupling.acceleration.kind = "constant" and '
                f'omega = 1.0 (got kind = "{self.acceleration.kind}", omega = {self.acceleration.omega:g}), or '
                'leave [coupling.acceleration] out')
        return self


ENDPOINT_PATTERN = r"^(tcp://[^\s:]+:[0-9]{1,5}|ipc://\S+)$"
Endpoint = Annotated[str, Field(pattern=ENDPOINT_PATTERN)]


def _endpoint_or_fmu(value):
    if value is None or value == "fmu":
        return value
    if isinstance(value, str) and re.fullmatch(ENDPOINT_PATTERN, value):
        return value
    raise ValueError(f'expected "fmu" or an endpoint tcp://HOST:PORT or ipc://PATH, got {value!r}')


class Services(Strict):
    """Participant services already running (e.g. on other hosts), by kind; the others are launched.
    solid = "fmu": the case's solid built as an FMU and driven through fmpy by the coupler (as `--solid fmu`)."""
    solid: Annotated[str | None, BeforeValidator(_endpoint_or_fmu)] = None
    fluid: Endpoint | None = None
    # liveness (docs/protocol.md, heartbeat): the coupler pings each service every quarter of heartbeat_interval
    # and takes one silent for two intervals as lost; a service exits after coupler_timeout without word from
    # the coupler; an advance running longer than advance_timeout is declared stuck (default: 20 x the slowest
    # advance so far, at least 300 s)
    # CurveZMQ for the services named above: a directory `sphfsi keys generate` wrote (client.key_secret,
    # server.key), relative to the working directory; launched services always get keys of their own
    curve: str | None = None
    heartbeat_interval: Annotated[float, Field(ge=0.05, le=60.0)] = 1.0
    coupler_timeout: Annotated[float, Field(gt=0.0, le=7 * 24 * 3600.0)] = 120.0
    advance_timeout: PositiveFloat | None = None
    # how long the coupler waits for a service named here to accept a connection and answer its handshake (one
    # still starting is waited for; one refusing for this long is reported as not listening)
    connect_timeout: Annotated[float, Field(gt=0.0, le=3600.0)] = 10.0

    @model_validator(mode="after")
    def _timeout_after_heartbeats(self):
        if self.coupler_timeout < 2.0 * self.heartbeat_interval:
            raise ValueError(f"coupler_timeout ({self.coupler_timeout:g} s) must be at least two heartbeat "
                             f"intervals ({2.0 * self.heartbeat_interval:g} s)")
        return self

    def liveness(self) -> dict:
        """The heartbeat settings as RemoteParticipant takes them."""
        return {"heartbeat_interval": self.heartbeat_interval, "coupler_timeout": self.coupler_timeout,
                "advance_timeout": self.advance_timeout}

    @property
    def solid_is_fmu(self) -> bool:
        return self.solid == "fmu"

    def endpoints(self) -> dict[str, str]:
        """kind -> endpoint of the services named here (the solid FMU is none)."""
        return {k: getattr(self, k) for k in ("solid", "fluid") if getattr(self, k) and getattr(self, k) != "fmu"}
