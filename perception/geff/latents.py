"""The scene latent: a sparse set of latent points in the world frame (the paper's f_enc(D)).

Each point carries its world position (m), its latent vector, and the rotation R_world_cam of
the view that produced it: decoders express query offsets in that camera's frame so the learned
geometry does not depend on where the robot stood. The paper's incremental operator
f_enc(D1 u D2) = f_enc(D1) (+) f_enc(D2) is `union`; `voxel_merge` bounds memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class LatentCloud:
    """positions (N, 3) world m; latents (N, C); rotations (N, 3, 3) R_world_cam; order (N,) int64
    insertion index (larger = newer); footprint (N,) m, the spacing between neighbouring latent
    pixels at this point's depth (the scale decoders measure offsets in)."""

    positions: torch.Tensor
    latents: torch.Tensor
    rotations: torch.Tensor
    order: torch.Tensor
    footprint: torch.Tensor

    def __post_init__(self) -> None:
        n = self.positions.shape[0]
        if self.positions.shape != (n, 3) or self.latents.shape[0] != n or self.latents.ndim != 2:
            raise ValueError(
                f"LatentCloud: positions {tuple(self.positions.shape)} and latents "
                f"{tuple(self.latents.shape)} must be (N, 3) and (N, C)"
            )
        if self.rotations.shape != (n, 3, 3) or self.order.shape != (n,) or self.footprint.shape != (n,):
            raise ValueError(
                f"LatentCloud: rotations {tuple(self.rotations.shape)} / order "
                f"{tuple(self.order.shape)} / footprint {tuple(self.footprint.shape)} must be (N, 3, 3) / (N,) / (N,)"
            )

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @property
    def dim(self) -> int:
        return int(self.latents.shape[1])

    @classmethod
    def empty(cls, dim: int, device: torch.device | str = "cpu") -> "LatentCloud":
        return cls(
            torch.zeros(0, 3, device=device),
            torch.zeros(0, dim, device=device),
            torch.zeros(0, 3, 3, device=device),
            torch.zeros(0, dtype=torch.int64, device=device),
            torch.zeros(0, device=device),
        )

    def union(self, other: "LatentCloud") -> "LatentCloud":
        """The paper's (+): concatenate; `other`'s points count as newer."""
        if len(self) and len(other) and self.dim != other.dim:
            raise ValueError(f"LatentCloud.union: latent dims differ ({self.dim} vs {other.dim})")
        base = int(self.order.max().item()) + 1 if len(self) else 0
        return LatentCloud(
            torch.cat([self.positions, other.positions]),
            torch.cat([self.latents, other.latents]),
            torch.cat([self.rotations, other.rotations]),
            torch.cat([self.order, other.order - (other.order.min() if len(other) else 0) + base]),
            torch.cat([self.footprint, other.footprint]),
        )

    def voxel_merge(self, voxel: float | np.ndarray) -> "LatentCloud":
        """Keep the newest point per voxel-sized cube (m); 0 keeps all. See `merge_index`."""
        if len(self) == 0 or np.all(np.asarray(voxel) <= 0):
            return self
        return self.select(torch.as_tensor(self.merge_index(voxel), device=self.positions.device))

    def merge_index(self, voxel: float | np.ndarray) -> np.ndarray:
        """Sorted indices of the points `voxel_merge` keeps. `voxel`: one size or one per point
        (points of different sizes never merge with each other).

        Newest rather than mean: latents from different views live in different camera frames
        and cannot be averaged meaningfully, and keeping the newest lets a changed scene win.
        """
        n = len(self)
        size = np.broadcast_to(np.asarray(voxel, dtype=np.float64), (n,))
        if n == 0 or np.all(size <= 0):
            return np.arange(n)
        pos = self.positions.detach().cpu().numpy().astype(np.float64)
        safe = np.where(size > 0, size, 1.0)
        keys = np.floor(pos / safe[:, None]).astype(np.int64)
        # Points with size 0 never merge: give each a unique key.
        keys[size <= 0] = np.arange(n)[size <= 0, None] + np.iinfo(np.int32).max
        keys = np.concatenate([keys, np.round(size * 1e4).astype(np.int64)[:, None]], axis=1)
        order = self.order.detach().cpu().numpy()
        newest_first = np.argsort(-order, kind="stable")
        _, first = np.unique(keys[newest_first], axis=0, return_index=True)
        return np.sort(newest_first[first])

    def select(self, index: torch.Tensor) -> "LatentCloud":
        """The points at `index` (integer indices or a boolean mask), in that order.
        `index_select`: on the CPU several times faster than advanced indexing (the backend
        selects from clouds of tens of thousands of ~400-d latents every frame)."""
        index = torch.as_tensor(index, device=self.positions.device)
        index = torch.nonzero(index)[:, 0] if index.dtype == torch.bool else index.long().reshape(-1)
        return LatentCloud(
            *(
                t.index_select(0, index)
                for t in (self.positions, self.latents, self.rotations, self.order, self.footprint)
            )
        )

    def detach(self) -> "LatentCloud":
        return LatentCloud(
            self.positions.detach(), self.latents.detach(), self.rotations.detach(), self.order, self.footprint.detach()
        )

    def to(self, device: torch.device | str) -> "LatentCloud":
        return LatentCloud(
            self.positions.to(device),
            self.latents.to(device),
            self.rotations.to(device),
            self.order.to(device),
            self.footprint.to(device),
        )
