"""Decoders conditioned only on the latent points: g_geo (SDF) and g_sem (+ colour).

Each query point x aggregates its k nearest latent points j. The offset x - p_j is expressed in
the frame of the camera that produced j (pose-equivariant), embedded together with j's latent
by a small MLP, and the neighbours are combined with softmax attention whose logits are learned
minus a learned multiple of the distance (so far latents fade out).

Offsets are measured in units of the latent's footprint (the spacing of latent pixels at its
depth), so near and far latents behave alike. g_geo predicts, per neighbour, a surface patch: a
unit normal and a radius from the latent, plus a learned correction. The patch's signed distance
is that of a solid column behind it, max(plane distance, tangential distance - radius): in front
of the patch it is the plane distance, beside it positive, so a ray passing a silhouette is not
stopped by the extension of a foreground plane. This strong prior is what lets a few minutes of
CPU training reach centimetre geometry; the correction and the attention learn the rest.
g_sem is view-independent (no ray direction) and, with the auxiliary input, blends the
neighbours' teacher features through a learned linear map plus a learned residual; this form is
linear in the per-neighbour terms, so rendered features (eq. 3) are computed by first rendering
the small hidden vector and the neighbour weights, then mapping to the D-dim space once per ray.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree
from torch import nn

from perception.geff.config import GeffConfig
from perception.geff.latents import LatentCloud


class NeighbourIndex:
    """k-nearest latent points by KD-tree (scipy); indices only, gradients flow through offsets.

    A KD-tree rather than torch.cdist: the scene latent grows to tens of thousands of points in
    the backend, where a dense Q x N distance matrix would not fit.
    """

    def __init__(self, positions: torch.Tensor, k: int) -> None:
        if positions.shape[0] == 0:
            raise ValueError("NeighbourIndex: the latent cloud is empty")
        self.k = min(k, int(positions.shape[0]))
        self.tree = cKDTree(positions.detach().cpu().numpy().astype(np.float64))
        self.device = positions.device

    def query(self, x: torch.Tensor) -> torch.Tensor:
        _, idx = self.tree.query(x.detach().cpu().numpy().astype(np.float64), k=self.k)
        idx = np.asarray(idx, dtype=np.int64).reshape(x.shape[0], self.k)
        return torch.as_tensor(idx, device=self.device)


@dataclass
class FieldCache:
    """Per-cloud precomputation shared by all queries against one scene latent."""

    cloud: LatentCloud
    index: NeighbourIndex
    geo_z: torch.Tensor  # (N, H) geometry latent projection
    geo_normal: torch.Tensor  # (N, 3) unit normals, camera frame of each latent
    geo_radius: torch.Tensor  # (N,) patch radius, m
    geo_shift: torch.Tensor  # (N, 3) patch centre offset from the latent point, camera frame, m
    geo_cut: torch.Tensor | None  # (N, 4): in-plane unit edge direction (camera frame) and offset (m), or None
    app_z: torch.Tensor  # (N, H) appearance latent projection
    sem_aux: torch.Tensor | None  # (N, D) mapped teacher features, or None without aux input


class _NeighbourMLP(nn.Module):
    """Embeds (latent projection, camera-frame offset) per neighbour; returns hidden and weights."""

    def __init__(self, hidden: int, outputs: int) -> None:
        super().__init__()
        self.offset = nn.Linear(3, hidden)
        self.body = nn.Sequential(nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.logit = nn.Linear(hidden, 1)
        self.out = nn.Linear(hidden, outputs)
        self.log_range = nn.Parameter(torch.tensor(float(np.log(0.35))))  # footprints

    def forward(
        self, z: torch.Tensor, rel: torch.Tensor, footprint: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """z (Q, k, H), rel (Q, k, 3) m, footprint (Q, k) m -> hidden, logits (Q, k), outputs."""
        relf = rel / footprint[..., None]
        h = self.body(z + self.offset(relf.clamp(-8.0, 8.0)))
        logits = self.logit(h)[..., 0] - relf.norm(dim=-1) / self.log_range.exp()
        return h, logits, self.out(h)


def relative_offsets(cloud: LatentCloud, idx: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """(Q, k, 3) offsets x - p_j in the camera frame of latent j."""
    d = x[:, None, :] - cloud.positions[idx]
    return torch.einsum("qkji,qkj->qki", cloud.rotations[idx], d)


class GeometryDecoder(nn.Module):
    """g_geo: signed distance (m), positive in free space."""

    def __init__(self, config: GeffConfig) -> None:
        super().__init__()
        self.z = nn.Linear(config.latent_dim, config.hidden)
        self.normal = nn.Linear(config.latent_dim, 3)
        self.radius = nn.Linear(config.latent_dim, 1)
        self.shift = nn.Linear(config.latent_dim, 3)
        self.radius_floor = float(config.radius_floor)
        self.cut: nn.Linear | None = nn.Linear(config.latent_dim, 4) if config.edge_cut else None
        self.mlp = _NeighbourMLP(config.hidden, 1)
        nn.init.zeros_(self.mlp.out.weight)
        nn.init.zeros_(self.mlp.out.bias)
        with torch.no_grad():  # start with normals facing the camera (-z optical)
            self.normal.weight.mul_(0.01)
            self.normal.bias.copy_(torch.tensor([0.0, 0.0, -1.0]))
            self.radius.weight.mul_(0.01)
            self.radius.bias.fill_(-1.0)  # softplus(-1) + 0.75 ~ 1.06 footprints
            self.shift.weight.mul_(0.01)
            self.shift.bias.zero_()
            if self.cut is not None:  # start with the cut 2 footprints out: no effect
                self.cut.weight.mul_(0.01)
                self.cut.bias.copy_(torch.tensor([1.0, 0.0, 0.0, 4.0]))

    def prepare(self, latents: torch.Tensor, footprint: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Per latent: projection (N, H), unit normal (N, 3) camera frame, patch radius (N,) m,
        patch centre shift (N, 3) m (in the tangent plane), and the edge cut (N, 4) or None.

        The radius never drops below `radius_floor` footprints (0.75: more than the 0.71 that a
        square grid of patches needs to leave no holes); the shift (at most half a footprint)
        lets a latent at a silhouette move its patch off the edge, which the CNN sees at full
        resolution. The edge cut (`edge_cut`) is a half-plane in the tangent plane, direction e
        and offset c in (0, 2) footprints: the patch ends where e . offset > c, so a latent next
        to a silhouette ends its patch on a straight edge where the CNN sees it, while keeping
        the full radius towards its neighbours on the same surface (no holes).
        """
        normal = F.normalize(self.normal(latents), dim=-1)
        radius = footprint * (self.radius_floor + F.softplus(self.radius(latents)[:, 0]))
        shift = 0.5 * footprint[:, None] * torch.tanh(self.shift(latents))
        shift = shift - (shift * normal).sum(-1, keepdim=True) * normal
        cut = None
        if self.cut is not None:
            raw = self.cut(latents)
            e = raw[:, :3] - (raw[:, :3] * normal).sum(-1, keepdim=True) * normal
            cut = torch.cat([F.normalize(e, dim=-1), (2.0 * footprint * torch.sigmoid(raw[:, 3]))[:, None]], dim=1)
        return self.z(latents), normal, radius, shift, cut

    def forward(self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        rel = relative_offsets(cache.cloud, idx, x)
        fp = cache.cloud.footprint[idx]
        _, logits, corr = self.mlp(cache.geo_z[idx], rel, fp)
        column = self._columns(cache, rel, idx, 0.3 * fp * corr[..., 0])
        # Soft union of the columns: the attention also prefers the smallest distance, so a point
        # inside any neighbour's column is inside (a plain mean would let outside neighbours win).
        w = torch.softmax(logits - column / (0.1 * fp), dim=-1)
        return (w * column).sum(-1)

    def prior(self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """The patch prior alone (m): `forward` without the per-neighbour MLP (no correction,
        attention by distance only). About 10x cheaper; rendering uses it to propose where the
        surface is before evaluating the full g_geo there."""
        rel = relative_offsets(cache.cloud, idx, x)
        fp = cache.cloud.footprint[idx]
        column = self._columns(cache, rel, idx, None)
        logits = -(rel / fp[..., None]).norm(dim=-1) / self.mlp.log_range.exp()
        w = torch.softmax(logits - column / (0.1 * fp), dim=-1)
        return (w * column).sum(-1)

    def _columns(
        self, cache: FieldCache, rel: torch.Tensor, idx: torch.Tensor, correction: torch.Tensor | None
    ) -> torch.Tensor:
        """(Q, k) SDF of each neighbour's solid column behind its patch (m)."""
        n = cache.geo_normal[idx]
        plane = (n * rel).sum(-1)
        if correction is not None:
            plane = plane + correction
        centred = rel - cache.geo_shift[idx]
        tangential = (centred - (n * centred).sum(-1, keepdim=True) * n).norm(dim=-1)
        column = torch.maximum(plane, tangential - cache.geo_radius[idx])
        if cache.geo_cut is not None:
            cut = cache.geo_cut[idx]
            column = torch.maximum(column, (rel * cut[..., :3]).sum(-1) - cut[..., 3])
        return column


class AppearanceDecoder(nn.Module):
    """g_sem and the colour head (one trunk): view-independent feature and RGB in [0, 1]."""

    def __init__(self, config: GeffConfig) -> None:
        super().__init__()
        self.config = config
        self.z = nn.Linear(config.latent_dim, config.hidden)
        self.mlp = _NeighbourMLP(config.hidden, 3)
        self.sem_out = nn.Linear(config.hidden, config.feature_dim)
        self.aux_map: nn.Linear | None = None
        if config.aux_input:
            self.aux_map = nn.Linear(config.feature_dim, config.feature_dim)
            with torch.no_grad():
                self.aux_map.weight.copy_(torch.eye(config.feature_dim))
                self.aux_map.bias.zero_()
            with torch.no_grad():
                self.sem_out.weight.mul_(0.1)

    def prepare(self, latents: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        aux = None
        if self.aux_map is not None:
            aux = self.aux_map(latents[:, self.config.cnn_channels :])
        return self.z(latents), aux

    def forward(
        self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(colour (Q, 3), semantic hidden (Q, H), neighbour weights (Q, k))."""
        rel = relative_offsets(cache.cloud, idx, x)
        h, logits, rgb = self.mlp(cache.app_z[idx], rel, cache.cloud.footprint[idx])
        w = torch.softmax(logits, dim=-1)
        colour = (w[..., None] * torch.sigmoid(rgb)).sum(1)
        hidden = (w[..., None] * h).sum(1)
        return colour, hidden, w

    def semantics(self, cache: FieldCache, hidden: torch.Tensor, w: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """g_sem at the query points from `forward`'s hidden and weights, (Q, D)."""
        out = self.sem_out(hidden)
        if cache.sem_aux is not None:
            # One neighbour at a time: gathering all k at once built a (Q, k, D) tensor that
            # made this the slowest step of the backend's integrate.
            for j in range(idx.shape[1]):
                out = out + w[:, j : j + 1] * cache.sem_aux.index_select(0, idx[:, j])
        return out
