"""The case schema's common pieces: strict models (unknown keys are errors, no casting, no inf or nan), boxes,
blocks of particles, vectors and names."""
from typing import Annotated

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
