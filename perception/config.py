"""The perception service's configuration (the mission's `perception:` mapping).

Every key has a default; unknown keys are errors that name the key, so a typo in a mission file
does not silently fall back to a default.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from perception.types import PerceptionError


class _Strict(BaseModel):
    # NaN and inf are refused as such; ranges below keep sizes within what memory allows.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class QueryConfig(_Strict):
    """Language queries (paper: cosine similarity, temperature softmax, summed positives)."""

    temperature: float = Field(0.07, ge=1e-3, le=10)
    # Canonical phrases every query competes with (LERF's set plus the paper's "ceiling").
    negatives: tuple[str, ...] = ("object", "things", "stuff", "texture", "wall", "floor", "ceiling")
    # locate: points scoring at least this take part in DBSCAN.
    threshold: float = Field(0.6, ge=0, le=1)
    eps: float = Field(0.06, ge=1e-3, le=1.0)  # m, DBSCAN radius for objects and receptacles
    min_samples: int = Field(5, ge=1)
    max_cluster_points: int = Field(20000, ge=100, le=1_000_000)  # DBSCAN input cap (highest scores kept)
    # locate: a text that locates nothing is tried as its WordNet synonyms (perception.lexicon).
    synonyms: bool = True
    # query_part: region around the object cluster searched for the part, m.
    part_margin: float = Field(0.03, ge=0)
    part_threshold: float = Field(0.5, ge=0, le=1)
    part_min_samples: int = Field(3, ge=1)
    part_negatives: tuple[str, ...] = ("object", "things", "stuff", "texture")


class GridConfig(_Strict):
    """The 2D semantic grid over `map` xy."""

    resolution: float = Field(0.05, ge=0.01, le=1.0)  # m per cell
    floor_z: float = 0.0  # m, height of the floor in `map`
    clearance: float = Field(0.08, ge=0)  # m above the floor that is still floor
    robot_height: float = Field(1.2, gt=0)  # m; points above are overhead, not obstacles
    min_points: int = Field(2, ge=1)  # occupied needs this many points in the cell
    max_point_size: float = Field(0.04, gt=0)  # m, coarser points (the far level) stay out of the grid
    robot_radius: float = Field(0.3, ge=0, le=5.0)  # m, occupancy inflated to lethal by this
    padding: float = Field(0.5, ge=0, le=20.0)  # m around the observed points
    affordance_threshold: float = Field(0.5, ge=0, le=1)  # cell score that counts as "is X"
    lethal_inflation: float = Field(0.5, ge=0, le=5.0)  # m, extra inflation around lethal affordances
    region_margin: float = Field(0.1, ge=0, le=2.0)  # m, finite-cost regions grown by this (blurred edges)
    region_seed_cells: int = Field(10, ge=1)  # cells a text must find before a region's own look is used
    # Things that move: a map point answering one of these texts (at `affordance_threshold`) is
    # forgotten once no view has seen it for `transient_memory` s (docs/perception.md, "People").
    transient: tuple[str, ...] = ("person",)
    transient_memory: float = Field(8.0, ge=0, le=3600)  # s
    # Default affordances (text -> extra cost; inf = lethal) used when grid() gets none.
    affordances: dict[str, Annotated[float, Field(allow_inf_nan=True)]] = Field(
        default_factory=lambda: {"person": math.inf, "lawn": 5.0}
    )


class ProjectionConfig(_Strict):
    """The projection backend's voxel map."""

    voxel_size: float = Field(0.03, ge=0.002, le=1.0)  # m, head (and any non-wrist) camera
    wrist_voxel_size: float = Field(0.005, ge=0.001, le=0.1)  # m, wrist camera
    wrist_cameras: tuple[str, ...] = ("wrist",)
    max_voxels: int = Field(300_000, ge=1000, le=10_000_000)  # bound on memory; least recently seen evicted
    max_depth: float = Field(4.0, gt=0, le=50.0)  # m, farther depth ignored (noise grows with z²)
    wrist_max_depth: float = Field(0.7, gt=0)  # m, wrist views only add close-up detail
    # The far level: head depth from max_depth to far_depth in coarse voxels, for locate only
    # (the grid ignores points coarser than grid.max_point_size); far_depth <= max_depth: off.
    far_depth: float = Field(8.0, ge=0, le=50.0)
    far_voxel_size: float = Field(0.05, ge=0.01, le=1.0)
    min_depth: float = Field(0.05, ge=0)
    max_weight: float = Field(400.0, ge=1)  # running-mean window, pixels
    min_update: float = Field(0.2, ge=0, le=1)  # least step of the mean per observation
    feature_dtype: Literal["float16", "float32"] = "float32"  # float16 halves memory, ~2x slower updates
    # Free-space carving: hits add 1 (capped), seeing through a voxel subtracts `miss`.
    carve: bool = True
    evidence_cap: float = Field(3.0, ge=1)
    miss: float = Field(1.0, gt=0)
    carve_margin: float = Field(0.05, ge=0)  # m in front of the measured depth
    carve_window: int = Field(5, ge=1, le=101)  # px, min-filter of depth: carve only if all see past
    carve_max_depth: float = Field(10.0, gt=0, le=100.0)  # m, measurements up to this carve free space


class TeacherConfig(_Strict):
    """`f_teacher`: simulated (from segmentation) or MaskCLIP (open_clip weights on disk)."""

    kind: Literal["simulated", "maskclip"] = "simulated"
    # simulated: the patch grid. By default `patch_rows` patches along the image height
    # (MaskCLIP sees a fixed-size input, so its grid does not grow with the camera's pixels);
    # `patch_px` instead fixes the patch size in pixels.
    patch_rows: int = Field(30, ge=1, le=512)
    patch_px: int | None = Field(None, ge=1)
    object_weight: float = Field(0.65, ge=0)
    part_weight: float = Field(0.35, ge=0)
    noise: float = Field(0.25, ge=0)  # norm of per-patch noise relative to a unit feature
    blur: float = Field(0.6, ge=0)  # Gaussian sigma in patches
    seed: int = 0
    # maskclip: open_clip model name and weights file.
    model: str = "ViT-B-16"
    weights: str | None = None
    input_size: int = Field(448, ge=32, le=4096)
    device: str = "cpu"


class TextConfig(_Strict):
    kind: Literal["minilm", "sentence-transformers", "clip"] = "minilm"
    model_path: str | None = None
    model: str | None = None  # clip: open_clip model name
    weights: str | None = None  # clip: weights file
    device: str = "cpu"


class PerceptionConfig(_Strict):
    """Top level: `backend`, `connect` (remote), and one section per part."""

    backend: Literal["projection", "geff"] = "projection"
    connect: str | None = None  # "tcp/HOST:PORT": use a remote service over Zenoh
    robot: str = "robot"  # namespace on a shared remote server
    timeout: float = Field(10.0, ge=0.01, le=3600)  # s, remote calls
    tls: dict[str, Any] | None = None  # passed through to Zenoh's transport/link/tls
    # Zenoh user/password authentication to a server with access control:
    # {user: NAME, password_file: PATH} (or password: TEXT, kept out of shared files).
    auth: dict[str, str] | None = None
    cameras: tuple[str, ...] = ("head", "wrist")
    query: QueryConfig = QueryConfig()
    grid: GridConfig = GridConfig()
    projection: ProjectionConfig = ProjectionConfig()
    teacher: TeacherConfig = TeacherConfig()
    text: TextConfig = TextConfig()
    geff: dict[str, Any] = Field(default_factory=dict)  # handed to the geff backend untouched

    @field_validator("auth")
    @classmethod
    def _auth(cls, v: dict[str, str] | None) -> dict[str, str] | None:
        if v is None:
            return v
        unknown = set(v) - {"user", "password", "password_file"}
        if unknown or "user" not in v or ("password" in v) == ("password_file" in v):
            raise ValueError("auth needs 'user' and one of 'password' or 'password_file'")
        return v

    @field_validator("connect")
    @classmethod
    def _endpoint(cls, v: str | None) -> str | None:
        if v is not None and not v.startswith(("tcp/", "tls/", "udp/", "quic/", "unixsock-stream/")):
            raise ValueError(f"endpoint must look like tcp/HOST:PORT, got {v!r}")
        return v


def parse_config(config: dict | PerceptionConfig | None, where: str = "perception") -> PerceptionConfig:
    """Validate a `perception:` mapping; errors name the offending key path."""
    if isinstance(config, PerceptionConfig):
        return config
    try:
        return PerceptionConfig.model_validate(config or {})
    except ValidationError as exc:
        problems = "; ".join(f"{where}.{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors())
        raise PerceptionError(problems) from None
