"""The case-file schema. Every key is declared here with its type, default and allowed range; unknown keys are
errors. docs/case-files.md documents the same keys.

Units are SI throughout (m, s, kg, Pa). Vectors are [x, y].
"""
import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from .coupling_choice import choose_interface, chosen_by_scene


def _as_tuple(value):
    # TOML arrays arrive as lists; fixed-length vectors are tuples in the schema
    return tuple(value) if isinstance(value, list) else value


Vec2 = Annotated[tuple[float, float], BeforeValidator(_as_tuple)]
PositiveFloat = Annotated[float, Field(gt=0.0)]
NonNegativeFloat = Annotated[float, Field(ge=0.0)]
Name = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class Box(Strict):
    """An axis-aligned rectangle [min, max]."""
    min: Vec2
    max: Vec2

    @model_validator(mode="after")
    def _ordered(self):
        if not (self.max[0] > self.min[0] and self.max[1] > self.min[1]):
            raise ValueError(f"max {list(self.max)} must exceed min {list(self.min)} in both x and y")
        return self


class Block(Box):
    """A rectangle filled with a square lattice of particles of spacing dx, at cell centres."""
    name: Name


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


class ElasticMaterial(Strict):
    """Isotropic linear elastic (plane strain). Give poisson_ratio and exactly one of the two moduli."""
    density: PositiveFloat
    poisson_ratio: Annotated[float, Field(gt=-1.0, lt=0.5)]
    youngs_modulus: PositiveFloat | None = None
    bulk_modulus: PositiveFloat | None = None

    @model_validator(mode="after")
    def _one_modulus(self):
        given = [k for k in ("youngs_modulus", "bulk_modulus") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of youngs_modulus, bulk_modulus "
                             f"(got {', '.join(given) if given else 'neither'})")
        return self

    @property
    def young(self) -> float:
        if self.youngs_modulus is not None:
            return self.youngs_modulus
        return 3.0 * self.bulk_modulus * (1.0 - 2.0 * self.poisson_ratio)

    @property
    def lame(self) -> tuple[float, float]:
        e, nu = self.young, self.poisson_ratio
        return e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), e / (2.0 * (1.0 + nu))


class ArtificialViscosity(Strict):
    """Monaghan artificial viscosity (METHOD Eq. 41-43); alpha = beta = 0 switches it off."""
    alpha: NonNegativeFloat = 1.0
    beta: NonNegativeFloat = 0.0


class InitialVelocity(Strict):
    """kind = "uniform": velocity `value` everywhere (clamped particles excepted).
    kind = "cantilever_mode": the first bending mode of a clamped-free beam along x (METHOD 6.1),
    v_y(x) = vf * c0 * f(x - root_x) / f(length), c0 = sqrt(K / rho)."""
    kind: Literal["uniform", "cantilever_mode"]
    value: Vec2 | None = None
    root_x: float | None = None
    length: PositiveFloat | None = None
    vf: float | None = None
    kl: PositiveFloat = 1.875

    @model_validator(mode="after")
    def _fields_for_kind(self):
        need = {"uniform": ["value"], "cantilever_mode": ["root_x", "length", "vf"]}[self.kind]
        other = {"uniform": ["root_x", "length", "vf"], "cantilever_mode": ["value"]}[self.kind]
        missing = [k for k in need if getattr(self, k) is None]
        extra = [k for k in other if getattr(self, k) is not None]
        if missing:
            raise ValueError(f"kind '{self.kind}' needs {', '.join(missing)}")
        if extra:
            raise ValueError(f"kind '{self.kind}' does not take {', '.join(extra)}")
        return self


class Solid(Strict):
    material: ElasticMaterial
    dx: PositiveFloat | None = None  # the solid's own particle spacing (default numerics.dx)
    blocks: Annotated[list[Block], Field(min_length=1)]
    sets: dict[Name, Box] = {}
    clamped: list[Name] = []  # names of blocks or sets whose particles are held at zero displacement
    initial_velocity: InitialVelocity | None = None
    # the sub-step as a fraction of the stable step h / c_p; above 0.4 the central differences with second-order
    # weights go unstable (the gate's solid at 0.4, the plate's at 0.45): 0.35 is the largest allowed
    cfl: Annotated[float, Field(gt=0.0, le=0.35)] = 0.3
    damping: NonNegativeFloat = 0.0  # Rayleigh mass-proportional damping xi [1/s], METHOD Eq. 45
    artificial_viscosity: ArtificialViscosity = ArtificialViscosity()
    # reference-gradient correction: "first_order" is Eq. 13-14 (exact for linear fields); "second_order" also
    # fits curvature (exact for quadratic fields, i.e. for bending, also at free surfaces); "none" is plain SPH
    kernel_correction: Literal["none", "first_order", "second_order"] = "second_order"
    # the solid's own weight: case.gravity acts on it as on the fluid (true), or not at all (false, as in the
    # paper's FSI cases)
    gravity: bool = True


class Turbulence(Strict):
    """Sub-particle-scale eddy viscosity (METHOD Eq. 3); z = coefficient, Delta = h."""
    model: Literal["sps"]
    coefficient: Annotated[float, Field(ge=0.1, le=0.25)] = 0.12


class FluidTimeStep(Strict):
    """Variable time step: the smallest of the CFL limit cfl h / max|u| (Eq. 48), the viscous limit
    viscous_number h^2 / nu and the force limit force_number sqrt(h / max|f|), clipped to dt_max. A step that
    would have to be shorter than dt_min stops the run."""
    cfl: Annotated[float, Field(gt=0.0, le=1.0)] = 0.25
    viscous_number: Annotated[float, Field(gt=0.0, le=1.0)] = 0.125
    force_number: Annotated[float, Field(gt=0.0, le=1.0)] = 0.25
    dt_max: PositiveFloat = 1e-3
    dt_min: PositiveFloat = 1e-7

    @model_validator(mode="after")
    def _ordered(self):
        if self.dt_min > self.dt_max:
            raise ValueError(f"dt_min = {self.dt_min:g} must not exceed dt_max = {self.dt_max:g}")
        return self


class PressureSolverSettings(Strict):
    """The PPE solve of every step (see benchmarks/ppe_solvers.py for the comparison behind the default)."""
    method: Literal["direct", "ilu_bicgstab", "ilu_gmres", "amg"] = "amg"
    # 1e-7: the baffle's first tip peak 46.4 / 46.2 / 46.5 mm at 1e-7 / 1e-8 / 1e-9, but 48.6 mm at 1e-6 (the
    # implicit coupling feels a looser pressure); the dam break's front and the gate's peak do not move at 1e-6
    # (docs/tradeoff.md). 4.8 BiCGSTAB iterations a dam-break step against 5.6 at 1e-8.
    rtol: Annotated[float, Field(gt=0.0, lt=1.0)] = 1e-7
    max_iterations: Annotated[int, Field(ge=1)] = 1000
    # steps one AMG hierarchy serves as the preconditioner (rebuilt sooner when a solve needs 2 iterations more
    # than the fresh one did); 1: a new hierarchy every step
    amg_reuse: Annotated[int, Field(ge=1, le=1000)] = 20


class Domain(Box):
    """Fluid particles leaving this box are removed and reported (`leaving = "remove"`) or stop the run."""
    leaving: Literal["stop", "remove"] = "stop"


class Wall(Box):
    """Fixed wall particles. kind = "tank": layers outside the rectangle [min, max] on the named sides (the
    fluid is inside); kind = "block": a solid rectangle of wall particles (an obstacle). `layers` defaults to
    the smallest number covering the kernel support 2h."""
    kind: Literal["tank", "block"]
    sides: list[Literal["left", "right", "bottom", "top"]] = ["left", "right", "bottom"]
    layers: Annotated[int, Field(ge=1, le=10)] | None = None


class MovingWall(Box):
    """A block of boundary particles moving at a prescribed constant velocity (a piston, a paddle). Its
    pressure and force are computed each step and written out (the way a structure enters the fluid)."""
    velocity: Vec2


class Fluid(Strict):
    density: PositiveFloat
    viscosity: NonNegativeFloat  # kinematic [m^2/s]; 0: inviscid (no viscous term is built into the step)
    blocks: Annotated[list[Block], Field(min_length=1)]
    walls: dict[Name, Wall] = {}
    moving_walls: dict[Name, MovingWall] = {}
    # particle shifting (METHOD section 3): the paper's free-surface-aware scheme, the plain one, or none
    shifting: Literal["none", "standard", "free_surface"] = "free_surface"
    # the shift per step, as the paper (Eq. 24: eps rbar every step, so that a smaller dt shifts more per unit of
    # time), or per travel (eps scaled by the step's dt max|u| / 0.25 h, as Xu et al.'s original form)
    shifting_per: Literal["step", "travel", "time"] = "time"
    shifting_coefficient: Annotated[float, Field(gt=0.0, le=0.5)] = 0.2
    # near-surface class: within this many h of a free-surface particle. METHOD section 3 says h; the default
    # is the kernel support 2h, because the rows between h and 2h below the surface have truncated supports
    # and their full shift pushes them up (docs/method-notes.md, "Fluid": the hydrostatic tank with 1 and 2)
    near_surface_radius: Annotated[float, Field(ge=1.0, le=2.0)] = 2.0
    kernel_correction: bool = True  # Eq. 13-14
    pressure_gradient: Literal["difference", "symmetric", "blended"] = "difference"
    # PPE rows: Eq. 12 as written, or less their error on linear fields (exact for a hydrostatic field next to a
    # free surface, where Eq. 12's truncated rows are not; docs/method-notes.md, "Consistent Laplacian")
    laplacian: Literal["standard", "consistent"] = "consistent"
    # the last projection's leftover divergence removed over tau = divergence_relaxation h / U (U the larger of the
    # fastest fluid speed and the scene's speed scale) rather than within each step, where it would put
    # leftover / dt into the pressure; 0: within each step (Eq. 17 as written; docs/method-notes.md)
    divergence_relaxation: Annotated[float, Field(ge=0.0, le=100.0)] = 0.25
    # what the relaxation holds back: the fluid's leftover divergence and the normal flow left at fixed walls
    # ("all"), or the walls' only ("walls", the fluid's own leftover removed within each step as in Eq. 17: the
    # coarse gate then converges in time, but a wide shallow still tank grows unstable from 7 s; measured on the
    # shipped cases in docs/tradeoff.md, "The time step")
    relaxed_leftover: Literal["all", "walls"] = "all"
    # the dry wall above the waterline in the particle classes, surface normals and shift, or only the wetted
    # walls (as the PPE's div r sees them): with it, the shift pushes the water at a side wall away from it
    dry_wall: Literal["included", "excluded"] = "excluded"
    # the projection's pressure gradient takes the fluid's negative (sub-atmospheric) pressures as they are, or as
    # zero: water that holds no tension (the PPE's suction behind impacts and in splashes pulls particles together)
    negative_pressure: Literal["kept", "zero"] = "kept"
    # P = 0 at the free-surface particles (Eq. 20-21 as written) or on the surface half a spacing outside them
    surface_pressure: Literal["zero", "half_spacing"] = "half_spacing"
    wall_slip: Literal["no_slip", "free_slip"] = "no_slip"
    turbulence: Turbulence | None = None
    time_step: FluidTimeStep = FluidTimeStep()
    pressure_solver: PressureSolverSettings = PressureSolverSettings()
    domain: Domain | None = None  # default: the walls' and blocks' bounding box grown by 10 % per side
    # a fluid speed above this many times the scene's speed scale (sqrt(2 g H) of the water's drop H, the fastest
    # moving wall, the structure's speed) stops the run as blowing up: the shipped cases reach 1.3-1.9 times
    speed_limit: Annotated[float, Field(ge=1.0, le=1000.0)] = 5.0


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


class Probe(Strict):
    """A probe sampled every probe_interval into probes.csv.

    body = "solid": a material point; columns <name>_x, <name>_y are its displacement from its start.
    body = "fluid", quantity = "front": the leading edge of the fluid along a floor; column <name>_x is the
        largest x + dx/2 of the fluid particles within `height` of the floor at y = floor that have another fluid
        particle within 1.5 dx (a droplet skating ahead is not the front), minus `origin`.
    body = "fluid", quantity = "pressure": the pressure at `position` (Shepard average of fluid and wall
        particles); column <name>_p."""
    body: Literal["solid", "fluid"]
    quantity: Literal["displacement", "front", "pressure"] = "displacement"
    position: Vec2 | None = None
    floor: float | None = None
    origin: float = 0.0
    height: PositiveFloat | None = None  # default 1.5 dx

    @model_validator(mode="after")
    def _fields_for_quantity(self):
        allowed = {"solid": ("displacement",), "fluid": ("front", "pressure")}[self.body]
        if self.quantity not in allowed:
            raise ValueError(f"quantity '{self.quantity}' is not available for body '{self.body}' "
                             f"(choose {', '.join(allowed)})")
        if self.quantity in ("displacement", "pressure") and self.position is None:
            raise ValueError(f"quantity '{self.quantity}' needs a position")
        if self.quantity == "front" and self.floor is None:
            raise ValueError("quantity 'front' needs floor (the y of the floor)")
        return self


class Validation(Strict):
    """What a run is compared against after it ends (written to validation.json and plotted).

    oscillating_plate: probe, length, thickness (and optionally reference_period/amplitude).
    hydrostatic: probe (a pressure probe on the floor), depth; bottom pressure against rho g depth, the largest
        particle speed against sqrt(g depth), splash particles; pressure_tolerance, speed_tolerance.
    dam_break_front: probe (a front probe), length (the column width L); front against the inviscid MPS result
        of Koshizuka & Oka (1996) up to t* = t_star_max, their experiment beside it; tolerance (relative).
    elastic_gate: probe (the gate's free end); the peak horizontal displacement and its time against the method's
        published ISPH-SPH result (Khayyer et al. 2018; bounds 10 %, 0.02 s), the experiment of Antoci et al. (2007)
        beside it.
    elastic_baffle: probe (the upper-left corner); first peak of the horizontal displacement against the PFEM
        curve of Idelsohn et al. (2008) (bound 10 %).
    water_column_plate: probe (the plate's mid-span), length, thickness (the plate's), depth (the water's); the mean
        mid-span deflection over 0.25-0.5 s against clamped-clamped plane-strain beam theory (tolerance), the
        largest particle speed from 0.25 s on against sqrt(g depth) (speed_tolerance)."""
    kind: Literal["oscillating_plate", "hydrostatic", "dam_break_front", "elastic_gate", "elastic_baffle",
                  "water_column_plate"]
    probe: Name
    length: PositiveFloat | None = None
    thickness: PositiveFloat | None = None
    depth: PositiveFloat | None = None
    pressure_tolerance: PositiveFloat = 0.01
    speed_tolerance: PositiveFloat = 0.01
    tolerance: PositiveFloat = 0.05
    t_star_max: PositiveFloat = 2.5
    # published values to measure the error against (dimensionless period t c0/L and amplitude A/L);
    # without them the errors are against the linear beam formula evaluated for this case
    reference_period: PositiveFloat | None = None
    reference_amplitude: PositiveFloat | None = None

    @model_validator(mode="after")
    def _fields_for_kind(self):
        need = {"oscillating_plate": ["length", "thickness"], "hydrostatic": ["depth"],
                "dam_break_front": ["length"], "elastic_gate": [], "elastic_baffle": [],
                "water_column_plate": ["length", "thickness", "depth"]}[self.kind]
        missing = [k for k in need if getattr(self, k) is None]
        if missing:
            raise ValueError(f"kind '{self.kind}' needs {', '.join(missing)}")
        return self

    @model_validator(mode="after")
    def _both_or_neither(self):
        if (self.reference_period is None) != (self.reference_amplitude is None):
            raise ValueError("give both reference_period and reference_amplitude, or neither")
        return self


class Case(Strict):
    case: CaseInfo
    numerics: Numerics
    output: Output
    solid: Solid | None = None
    fluid: Fluid | None = None
    coupling: Coupling | None = None  # default for a scene with both: explicit
    services: Services | None = None
    probes: dict[Name, Probe] = {}
    validation: Validation | None = None
    # per level, the key paths and values it sets (e.g. "numerics.dx" = 0.0073), with the error and wall time
    # measured at them in comments; applied when the case is loaded (core/case/load.py)
    fidelity: dict[Literal["draft", "fine"], dict[str, Any]] = {}

    @model_validator(mode="after")
    def _has_participant(self):
        if self.solid is None and self.fluid is None:
            raise ValueError("the case declares no participant: add a [solid] or a [fluid] section")
        if self.coupling is not None and (self.solid is None or self.fluid is None):
            raise ValueError("a [coupling] section needs both a [solid] and a [fluid]")
        return self

    @model_validator(mode="after")
    def _intervals_advance_time(self):
        """Every output interval lets time advance between its instants: at least end_time / MAX_INTERVALS, and in
        a fluid scene the frame and probe intervals at least fluid.time_step.dt_min, the shortest step the fluid may
        take (an interval below it would cut every step to the interval)."""
        end = self.case.end_time
        for key in ("interval", "probe_interval", "checkpoint_interval"):
            value = getattr(self.output, key, None)
            name = f"output.{key}"
            if value is None and key == "probe_interval":
                value, name = self.probe_interval, "output.probe_interval (default output.interval / 20)"
            if value is None:
                continue
            if end / value > MAX_INTERVALS:
                raise ValueError(f"{name} = {value:g} s: {end / value:.3g} intervals to case.end_time = {end:g} s, "
                                 f"more than {MAX_INTERVALS:,.0f}: time would stand still between them; choose at "
                                 f"least case.end_time / {MAX_INTERVALS:,.0f} = {end / MAX_INTERVALS:.3g} s")
            if self.fluid is not None and key != "checkpoint_interval" and value < self.fluid.time_step.dt_min:
                raise ValueError(f"{name} = {value:g} s: below fluid.time_step.dt_min = "
                                 f"{self.fluid.time_step.dt_min:g} s, the shortest step the fluid may take (every step "
                                 f"would be cut to the interval); choose a larger {name.split(' ')[0]}")
        return self

    @property
    def coupled(self) -> bool:
        return self.solid is not None and self.fluid is not None

    @property
    def coupling_settings(self) -> "Coupling":
        """The case's [coupling], with the interface the scene chooses (core/case/coupling_choice.py) where the
        case sets neither the scheme nor the interface."""
        c = self.coupling or Coupling()
        if self.coupled and chosen_by_scene(self.coupling):
            choice = choose_interface(self)
            chosen = {"scheme": choice.scheme, "interface": choice.interface}
            if choice.scheme == "implicit" and choice.interface == "robin" and "predictor" not in c.model_fields_set:
                chosen["predictor"] = "acceleration"   # the second-order first guess of the shipped gate and baffle
            # validated anew: the implicit Robin iteration's acceleration follows from the pair
            c = Coupling.model_validate({**c.model_dump(exclude_unset=True), **chosen})
        return c

    @model_validator(mode="after")
    def _validation_probe_exists(self):
        if self.validation is not None and self.validation.probe not in self.probes:
            raise ValueError(f"validation.probe '{self.validation.probe}' is not one of the probes "
                             f"({', '.join(self.probes) or 'none declared'})")
        for name, probe in self.probes.items():
            if getattr(self, probe.body) is None:
                raise ValueError(f"probes.{name}.body = '{probe.body}' but the case has no [{probe.body}] section")
        return self

    @property
    def solid_dx(self) -> float:
        """The solid's particle spacing: solid.dx, else numerics.dx."""
        return self.solid.dx or self.numerics.dx

    @property
    def solid_h(self) -> float:
        """The solid's smoothing length, h_over_dx times its own spacing."""
        return self.numerics.h_over_dx * self.solid_dx

    @property
    def probe_interval(self) -> float:
        return self.output.probe_interval or self.output.interval / 20.0

    @property
    def checkpoint_interval(self) -> float:
        """Simulated time between checkpoints (taken at the first output or probe instant from then on)."""
        return self.output.checkpoint_interval or self.case.end_time / 20.0
