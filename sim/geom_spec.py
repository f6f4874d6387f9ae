"""An object's shape in the world file format: MuJoCo primitives, each labelled with its part.

The bottom of the world format (`sim/world_spec.py`) and of the object library
(`sim/object_library.py`), which both build objects from these.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

GeomType = Literal["box", "cylinder", "capsule", "sphere", "ellipsoid"]
Category = Literal["misc", "office", "culinary", "tool", "cart", "other"]

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]


class Strict(BaseModel):
    """A world-file entry: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class GeomSpec(Strict):
    """One MuJoCo primitive of an object, in the object's frame (origin at its bottom centre).

    `size` follows MuJoCo: box half-extents (3), cylinder/capsule (radius, half-length),
    sphere (radius), ellipsoid (3 radii). `euler` in degrees (xyz, intrinsic as in MJCF default).
    """

    type: GeomType
    size: tuple[float, ...]
    part: str = Field(min_length=1)
    part_names: tuple[str, ...] = Field(
        default=(), description="other names people use for this part, e.g. 'handle' for a grip"
    )
    pos: Vec3 = (0.0, 0.0, 0.0)
    euler: Vec3 = (0.0, 0.0, 0.0)
    rgba: RGBA | None = None

    @model_validator(mode="after")
    def _size_arity(self) -> "GeomSpec":
        need = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1, "ellipsoid": 3}[self.type]
        if len(self.size) != need:
            raise ValueError(f"{self.type} needs {need} size values, got {len(self.size)}")
        if min(self.size) <= 0:
            raise ValueError("sizes must be > 0")
        return self
