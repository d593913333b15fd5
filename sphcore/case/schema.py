"""The case-file schema. Every key is declared here with its type, default and allowed range; unknown keys are
errors. README.md's case-file reference documents the same keys.

Units are SI throughout (m, s, kg, Pa). Vectors are [x, y].
"""
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator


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


class Numerics(Strict):
    dx: PositiveFloat
    h_over_dx: Annotated[float, Field(gt=1.0, le=2.0)] = 1.2


class Output(Strict):
    interval: PositiveFloat
    probe_interval: PositiveFloat | None = None  # default: interval / 20
    progress_interval: PositiveFloat = 2.0  # wall-clock seconds between progress lines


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
    blocks: Annotated[list[Block], Field(min_length=1)]
    sets: dict[Name, Box] = {}
    clamped: list[Name] = []  # names of blocks or sets whose particles are held at zero displacement
    initial_velocity: InitialVelocity | None = None
    cfl: Annotated[float, Field(gt=0.0, le=1.0)] = 0.3
    damping: NonNegativeFloat = 0.0  # Rayleigh mass-proportional damping xi [1/s], METHOD Eq. 45
    artificial_viscosity: ArtificialViscosity = ArtificialViscosity()
    # reference-gradient correction: "first_order" is Eq. 13-14 (exact for linear fields); "second_order" also
    # fits curvature (exact for quadratic fields, i.e. for bending, also at free surfaces); "none" is plain SPH
    kernel_correction: Literal["none", "first_order", "second_order"] = "second_order"


class Probe(Strict):
    """A material point tracked over time; probes.csv reports its displacement from its start position."""
    body: Literal["solid"]
    position: Vec2


class Validation(Strict):
    """What a run is compared against after it ends (written to validation.json and plotted)."""
    kind: Literal["oscillating_plate"]
    probe: Name
    length: PositiveFloat
    thickness: PositiveFloat
    # published values to measure the error against (dimensionless period t c0/L and amplitude A/L);
    # without them the errors are against the linear beam formula evaluated for this case
    reference_period: PositiveFloat | None = None
    reference_amplitude: PositiveFloat | None = None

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
    probes: dict[Name, Probe] = {}
    validation: Validation | None = None

    @model_validator(mode="after")
    def _has_participant(self):
        if self.solid is None:
            raise ValueError("the case declares no participant: add a [solid] section")
        return self

    @model_validator(mode="after")
    def _validation_probe_exists(self):
        if self.validation is not None and self.validation.probe not in self.probes:
            raise ValueError(f"validation.probe '{self.validation.probe}' is not one of the probes "
                             f"({', '.join(self.probes) or 'none declared'})")
        return self

    @property
    def probe_interval(self) -> float:
        return self.output.probe_interval or self.output.interval / 20.0
