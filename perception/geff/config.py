"""The GeFF model's configuration: one frozen dataclass, stored in every checkpoint."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping


@dataclass(frozen=True)
class LossWeights:
    """The paper's lambda_1..lambda_5 (colour, depth, SDF, Eikonal, feature), plus a hole
    penalty (1 - accumulated opacity)^2 on rays with measured depth, and the SDF bound loss on
    g_geo's patch prior that proposes samples (`GeometryDecoder.prior`) (ours)."""

    color: float = 1.0
    depth: float = 1.0
    sdf: float = 10.0
    eikonal: float = 0.1
    feature: float = 1.0
    hole: float = 0.5
    proposal: float = 1.0


# Values a stored config without these keys was trained with (the first shipped checkpoints).
# bounded_samples / bounded_fine_samples: what such configs rendered with before round 3's 8 + 6.
LEGACY: dict[str, Any] = {"edge_cut": False, "proposal": False, "bounded_samples": 16, "bounded_fine_samples": 8}


@dataclass(frozen=True)
class GeffConfig:
    """Architecture and rendering settings. Distances in metres, image sizes in pixels.

    image_height/width: working resolution frames are resized to before encoding and rendering.
    max_latents: at most this many latent points per frame (paper: 512).
    cnn_channels: output channels of the trainable encoder f_hat_enc.
    feature_dim: dimension of the teacher's / text encoder's embedding space (MiniLM: 384).
    aux_input: concatenate the teacher's 2D features to the latents (paper eq. 4).
    hidden: width of the decoders' per-neighbour MLPs.
    k_neighbours: latent points each decoder aggregates per query point.
    near/far: ray bounds for rendering (z-depth, m).
    coarse_samples/fine_samples: samples per ray (uniform, then importance) at inference over [near, far].
    bounded_samples/bounded_fine_samples: the same when rays are bounded by the latents' depth
    range (`GeffModel.ray_bounds`); bound_margin (m) widens that range. proposal: the bounded
    coarse pass evaluates only g_geo's patch prior (trained with its own SDF loss), the full
    g_geo only at the fine samples.
    init_sharpness: initial NeuS sharpness s (1/m) of the sigmoid in eq. 5.
    merge_voxel: voxel size (m) for merging the scene latent; 0 keeps every latent point.
    radius_floor: smallest g_geo patch radius, in footprints.
    edge_cut: each g_geo patch also has a learned straight edge (a half-plane cut) in its
    tangent plane; see `decoders.GeometryDecoder.prepare`.
    """

    image_height: int = 72
    image_width: int = 96
    max_latents: int = 512
    cnn_channels: int = 32
    feature_dim: int = 384
    aux_input: bool = True
    hidden: int = 64
    k_neighbours: int = 8
    near: float = 0.05
    far: float = 8.0
    coarse_samples: int = 48
    fine_samples: int = 24
    bounded_samples: int = 8  # 16 + 8 before issue 17 round 3: 8 + 6 was no worse on validation views, 0.62x the time
    bounded_fine_samples: int = 6
    bound_margin: float = 0.05
    proposal: bool = True
    init_sharpness: float = 300.0
    merge_voxel: float = 0.04
    radius_floor: float = 0.75
    edge_cut: bool = True
    loss: LossWeights = LossWeights()

    def __post_init__(self) -> None:
        for name in (
            "image_height",
            "image_width",
            "max_latents",
            "cnn_channels",
            "feature_dim",
            "hidden",
            "k_neighbours",
            "coarse_samples",
            "fine_samples",
            "bounded_samples",
            "bounded_fine_samples",
        ):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"GeffConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        if not 0.0 < self.near < self.far:
            raise ValueError(f"GeffConfig: need 0 < near < far, got near={self.near}, far={self.far}")
        if not 0.0 < self.radius_floor:
            raise ValueError(f"GeffConfig.radius_floor must be > 0 footprints, got {self.radius_floor}")
        if self.bound_margin < 0:
            raise ValueError(f"GeffConfig.bound_margin must be >= 0 m, got {self.bound_margin}")
        if self.merge_voxel < 0:
            raise ValueError(f"GeffConfig.merge_voxel must be >= 0, got {self.merge_voxel}")

    @property
    def latent_dim(self) -> int:
        """Channels of one latent point: CNN features, plus the teacher's when aux_input."""
        return self.cnn_channels + (self.feature_dim if self.aux_input else 0)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "config") -> "GeffConfig":
        """Build from a mapping; unknown keys are an error naming `where` and the key."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{where}: unknown GeffConfig key(s) {unknown}; known: {sorted(known)}")
        values = dict(data)
        for key, old in LEGACY.items():  # checkpoints written before the key existed
            values.setdefault(key, old)
        if "loss" in values and not isinstance(values["loss"], LossWeights):
            loss = dict(values["loss"])
            lknown = {f.name for f in fields(LossWeights)}
            bad = sorted(set(loss) - lknown)
            if bad:
                raise ValueError(f"{where}: unknown loss weight(s) {bad}; known: {sorted(lknown)}")
            values["loss"] = LossWeights(**loss)
        return cls(**values)

    def architecture_mismatch(self, other: "GeffConfig") -> list[str]:
        """Fields that change parameter shapes or meaning, and differ between self and other."""
        keys = ("cnn_channels", "feature_dim", "aux_input", "hidden", "k_neighbours", "edge_cut")
        return [
            f"{k}: {getattr(self, k)!r} != {getattr(other, k)!r}" for k in keys if getattr(self, k) != getattr(other, k)
        ]
