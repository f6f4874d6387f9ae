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

import warnings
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
        """z (Q, k, H), rel (Q, k, 3) m, footprint (Q, k) m -> hidden, logits (Q, k), outputs.

        `body(z + offset(relf))` written as fused ops (one addmm with z as its input, in-place
        ReLUs, the logit and output heads as one matrix): each pass over the (Q k, H)
        activations costs as much as a small matmul on the CPU. Autograd-safe: addmm does not
        keep its output, so the in-place ReLUs overwrite nothing backward needs."""
        relf = rel / footprint[..., None]
        H = z.shape[-1]
        lin = self.body[1]
        h = torch.addmm(
            (z + self.offset.bias).reshape(-1, H), relf.clamp(-8.0, 8.0).reshape(-1, 3), self.offset.weight.t()
        )
        h = F.linear(h.relu_(), lin.weight, lin.bias).relu_()
        heads = F.linear(
            h, torch.cat([self.logit.weight, self.out.weight]), torch.cat([self.logit.bias, self.out.bias])
        ).reshape(*z.shape[:-1], -1)
        logits = heads[..., 0] - relf.norm(dim=-1) / self.log_range.exp()
        return h.reshape(*z.shape), logits, heads[..., 1:]


def gather(rows: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """rows[idx] for a (Q, k) index: (Q, k, ...). `index_select` on the flat index: on the CPU
    about 4x faster than advanced indexing, which made gathers a sixth of the backend's time."""
    return rows.index_select(0, idx.reshape(-1)).reshape(*idx.shape, *rows.shape[1:])


def relative_offsets(cloud: LatentCloud, idx: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """(Q, k, 3) offsets x - p_j in the camera frame of latent j."""
    d = x[:, None, :] - gather(cloud.positions, idx)
    return torch.einsum("qkji,qkj->qki", gather(cloud.rotations, idx), d)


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

    def forward(
        self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor, rel: torch.Tensor | None = None
    ) -> torch.Tensor:
        """SDF (Q,) m at x (Q, 3) from neighbours idx (Q, k); rel: `relative_offsets(cache.cloud,
        idx, x)` if the caller has it (g_sem at the same points can share it)."""
        rel = relative_offsets(cache.cloud, idx, x) if rel is None else rel
        fp = gather(cache.cloud.footprint, idx)
        _, logits, corr = self.mlp(gather(cache.geo_z, idx), rel, fp)
        column = self._columns(cache, rel, idx, 0.3 * fp * corr[..., 0])
        # Soft union of the columns: the attention also prefers the smallest distance, so a point
        # inside any neighbour's column is inside (a plain mean would let outside neighbours win).
        w = torch.softmax(logits - column / (0.1 * fp), dim=-1)
        return (w * column).sum(-1)

    def prior(self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """The patch prior alone (m): `forward` without the per-neighbour MLP (no correction,
        attention by distance only). About 10x cheaper; rendering uses it to propose where the
        surface is before evaluating the full g_geo there. Computed in the world frame (see
        `_world_columns`); differentiable (training's proposal loss)."""
        d, dist, fp, column, _ = self._world_columns(cache, x, idx, face_grad=False)
        w = torch.softmax(-dist / (fp * self.mlp.log_range.exp()) - column / (0.1 * fp), dim=-1)
        return (w * column).sum(-1)

    def prior_and_grad(
        self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """`prior` (Q,) m and its gradient in x (Q, 3), in closed form, without autograd.

        The prior is a softmax-weighted sum P = sum_j w_j c_j of column SDFs c_j with logits
        l_j = -|x - p_j| / (f_j range) - c_j / (0.1 f_j), so dP/dx = sum_j w_j dc_j/dx +
        sum_j w_j (c_j - P) dl_j/dx, and dc_j/dx is the gradient of the column's active face (the
        plane's normal, the tangential direction away from the patch centre, or the cut's
        direction). The backend's Newton steps use it: autograd through `prior` cost 5x as much.
        Equal to autograd's gradient up to float rounding (and at ties between faces, a set of
        measure zero, where autograd splits the gradient).
        """
        d, dist, fp, column, g_col = self._world_columns(cache, x, idx, face_grad=True)
        assert g_col is not None
        scale = self.mlp.log_range.exp()
        w = torch.softmax(-dist / (fp * scale) - column / (0.1 * fp), dim=-1)
        prior = (w * column).sum(-1)
        g_logit = -d / (dist.clamp_min(1e-12) * fp * scale)[..., None] - g_col / (0.1 * fp)[..., None]
        grad = (w[..., None] * g_col).sum(1) + ((w * (column - prior[:, None]))[..., None] * g_logit).sum(1)
        return prior, grad

    def _world_columns(
        self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor, face_grad: bool
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """`_columns` without correction, in the world frame: each latent's normal, shift and cut
        direction are rotated once (N rotations) instead of every offset into its camera frame
        (Q k rotations, a fifth of the prior's cost). Returns the offsets x - p_j (Q, k, 3),
        their lengths (Q, k) m, footprints (Q, k) m, column SDFs (Q, k) m and, with face_grad,
        each column's gradient in x (Q, k, 3) (its active face's direction)."""
        rot = cache.cloud.rotations
        d = x[:, None, :] - gather(cache.cloud.positions, idx)
        fp = gather(cache.cloud.footprint, idx)
        n = gather(torch.einsum("nij,nj->ni", rot, cache.geo_normal), idx)
        plane = (n * d).sum(-1)
        centred = d - gather(torch.einsum("nij,nj->ni", rot, cache.geo_shift), idx)
        tv = centred - (n * centred).sum(-1, keepdim=True) * n
        tang = tv.norm(dim=-1)
        side = tang - gather(cache.geo_radius, idx)
        column = torch.maximum(plane, side)
        g_col = torch.where((side > plane)[..., None], tv / tang.clamp_min(1e-12)[..., None], n) if face_grad else None
        if cache.geo_cut is not None:
            e = gather(torch.einsum("nij,nj->ni", rot, cache.geo_cut[:, :3]), idx)
            edge = (d * e).sum(-1) - gather(cache.geo_cut[:, 3], idx)
            if g_col is not None:
                g_col = torch.where((edge > column)[..., None], e, g_col)
            column = torch.maximum(column, edge)
        return d, d.norm(dim=-1), fp, column, g_col

    def _columns(
        self, cache: FieldCache, rel: torch.Tensor, idx: torch.Tensor, correction: torch.Tensor | None
    ) -> torch.Tensor:
        """(Q, k) SDF of each neighbour's solid column behind its patch (m)."""
        n = gather(cache.geo_normal, idx)
        plane = (n * rel).sum(-1)
        if correction is not None:
            plane = plane + correction
        centred = rel - gather(cache.geo_shift, idx)
        tangential = (centred - (n * centred).sum(-1, keepdim=True) * n).norm(dim=-1)
        column = torch.maximum(plane, tangential - gather(cache.geo_radius, idx))
        if cache.geo_cut is not None:
            cut = gather(cache.geo_cut, idx)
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
        self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor, rel: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(colour (Q, 3), semantic hidden (Q, H), neighbour weights (Q, k)); rel as for g_geo."""
        rel = relative_offsets(cache.cloud, idx, x) if rel is None else rel
        h, logits, rgb = self.mlp(gather(cache.app_z, idx), rel, gather(cache.cloud.footprint, idx))
        w = torch.softmax(logits, dim=-1)
        colour = (w[..., None] * torch.sigmoid(rgb)).sum(1)
        hidden = (w[..., None] * h).sum(1)
        return colour, hidden, w

    def semantics(self, cache: FieldCache, hidden: torch.Tensor, w: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """g_sem at the query points from `forward`'s hidden and weights, (Q, D)."""
        out = self.sem_out(hidden)
        if cache.sem_aux is not None:
            out = out + neighbour_sum(w, idx, cache.sem_aux)
        return out


def neighbour_sum(w: torch.Tensor, idx: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
    """sum_j w[q, j] rows[idx[q, j]] for weights w (Q, k) and rows (N, D): (Q, D).

    A sparse (Q x N) matrix with k entries a row, times rows: gathering a (Q, k, D) tensor was
    the slowest step of the backend's integrate, and even one neighbour at a time 5x slower
    than this. Without gradients only (the backend's decoding); under autograd the gather form.
    """
    if torch.is_grad_enabled() and (w.requires_grad or rows.requires_grad):
        return (w[..., None] * gather(rows, idx)).sum(1)
    Q, k = idx.shape
    crow = torch.arange(0, Q * k + 1, k, device=idx.device)
    with warnings.catch_warnings():  # torch calls CSR support "beta"; CSR x dense is all that is used
        warnings.simplefilter("ignore", UserWarning)
        m = torch.sparse_csr_tensor(crow, idx.reshape(-1), w.reshape(-1).to(rows.dtype), (Q, rows.shape[0]))
    return m @ rows
