"""The `geff` map backend: frames -> scene latent -> decoded surface points with g_sem features.

`integrate` encodes the frame into latent points (f_enc, with the teacher's features as the
auxiliary input), carves away older latents the new view sees through (moved or departed things),
adds the new ones (the paper's incremental (+)) and merges them per voxel to bound memory. The
map handed to queries, clustering, the grid and distances is *decoded* from the latents, as in the
paper: around each new latent a 3 x 3 patch of seeds in its tangent plane is projected onto the
zero level set of g_geo (Newton steps along the patch prior's gradient, the full g_geo evaluated
once per seed; `project_to_surface`), seeds that do not converge are dropped, and g_sem gives
each surviving point its feature. Everything downstream is the same code as the
projection backend (`perception.service.MapPerceptionService`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from scipy.ndimage import minimum_filter

from drivers.camera import RGBDFrame
from perception.geff.checkpoint import CheckpointError, load_checkpoint
from perception.geff.decoders import FieldCache, relative_offsets
from perception.geff.encoder import FrameTensors, prepare_frame
from perception.geff.latents import LatentCloud
from perception.geff.model import GeffModel
from perception.pointmap import PointMap
from perception.teachers import TeacherFeatures
from perception.types import PerceptionError

DEFAULT_CHECKPOINT = Path(__file__).with_name("data") / "geff_small.pt"


@dataclass(frozen=True)
class GeffBackendConfig:
    """The `perception: {geff: {...}}` mapping.

    checkpoint: model file (default: the shipped small checkpoint). device: "cpu", "cuda" or
    "auto". merge_voxel / wrist_merge_voxel: latent merge cube (m) for head / wrist frames.
    max_latents: bound on the scene latent (oldest evicted). carve: drop latents a new view sees
    through by more than carve_margin (m). max_depth: farther depth is ignored (m).
    surface_tol: decoded points must have |s| below this after projection (m).
    """

    checkpoint: str = str(DEFAULT_CHECKPOINT)
    device: str = "auto"
    merge_voxel: float = 0.04
    wrist_merge_voxel: float = 0.008
    wrist_cameras: tuple[str, ...] = ("wrist",)
    max_latents: int = 60_000
    carve: bool = True
    carve_margin: float = 0.08
    max_depth: float = 6.0
    surface_tol: float = 0.02

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None) -> "GeffBackendConfig":
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise PerceptionError(f"perception.geff: unknown key(s) {unknown}; known: {sorted(known)}")
        if "wrist_cameras" in data:
            data["wrist_cameras"] = tuple(data["wrist_cameras"])
        try:
            cfg = cls(**data)
        except TypeError as exc:
            raise PerceptionError(f"perception.geff: {exc}") from exc
        for name in ("merge_voxel", "wrist_merge_voxel", "carve_margin", "max_depth", "surface_tol"):
            if not float(getattr(cfg, name)) >= 0:
                raise PerceptionError(f"perception.geff.{name}: must be >= 0, got {getattr(cfg, name)!r}")
        if int(cfg.max_latents) < 512:
            raise PerceptionError(f"perception.geff.max_latents: must be >= 512, got {cfg.max_latents}")
        return cfg


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def tangent_seeds(positions: torch.Tensor, normals: torch.Tensor, spacing: torch.Tensor) -> torch.Tensor:
    """(M, 9, 3) seeds on a 3 x 3 lattice of pitch spacing/3 in each latent's tangent plane."""
    dev = normals.device
    helper = torch.where(
        normals[:, 2:3].abs() < 0.9,
        torch.tensor([0.0, 0.0, 1.0], device=dev),
        torch.tensor([1.0, 0.0, 0.0], device=dev),
    )
    u = torch.nn.functional.normalize(torch.cross(normals, helper, dim=-1), dim=-1)
    v = torch.cross(normals, u, dim=-1)
    a = torch.tensor([-1.0, 0.0, 1.0], device=dev)
    aa, bb = torch.meshgrid(a, a, indexing="ij")
    off = aa.reshape(1, 9, 1) * u[:, None] + bb.reshape(1, 9, 1) * v[:, None]
    return positions[:, None] + off * (spacing[:, None, None] / 3.0)


def _newton_step(x: torch.Tensor, value: torch.Tensor, grad: torch.Tensor, max_step: torch.Tensor) -> torch.Tensor:
    """x - value grad / |grad|^2, the step clamped to max_step (m) per point."""
    step = value[:, None] * grad / grad.pow(2).sum(-1, keepdim=True).clamp_min(1e-6)
    norm = step.norm(dim=-1, keepdim=True)
    return x.detach() - step * torch.clamp(max_step[:, None] / norm.clamp_min(1e-9), max=1.0)


def _prior_and_grad(
    model: GeffModel, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.no_grad():
        return model.geometry.prior_and_grad(cache, x, idx)


def project_to_surface(
    model: GeffModel,
    cache: FieldCache,
    x: torch.Tensor,
    max_step: torch.Tensor,
    iterations: int = 2,
    use_prior: bool = False,
    tol: float | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Newton steps x <- x - s grad s / |grad s|^2 (each clamped to max_step m); returns the
    points, |s| (m) of the full g_geo where it was last evaluated, and the neighbour indices
    (Q, k) and offsets (Q, k, 3) at the returned points for g_sem.

    use_prior (models trained with the proposal loss): the step directions come from the patch
    prior's gradient (`GeometryDecoder.prior`: no MLP, closed form). Without tol (the exact
    path, issue 17 round 2): the first step's length from the prior, the second's from the full
    g_geo, which is evaluated again at the end for the test (two full passes).

    With tol (m, the caller's acceptance test |s| < tol; round 3): both steps take their length
    from the prior (the second with the seeds' own neighbours: the prior only proposes the step,
    and a KD query of every seed costs as much as the prior), then the full g_geo is evaluated
    once, with fresh neighbours. Seeds within tol there take one last Newton step on that value
    (direction: the prior's gradient at the step before), which is not evaluated again: its
    residual is second order in a value already below tol. Seeds the prior's steps left at
    |s| >= tol (about 14 % on the held-out views: where the MLP's correction moves the surface)
    take that step and are evaluated and tested again, as the exact path tests every seed. One
    full pass over all seeds instead of two, two KD queries instead of three; the decoded map
    differs from the exact path's within what the test allows (docs/geff.md, round 3).
    """
    if use_prior and tol is not None:
        idx = cache.index.query(x)
        prior, g = _prior_and_grad(model, cache, x, idx)
        x = _newton_step(x, prior, g, max_step)
        prior, g = _prior_and_grad(model, cache, x, idx)
        x = _newton_step(x, prior, g, max_step)
        idx = cache.index.query(x)
        with torch.no_grad():
            s = model.geometry(cache, x, idx, relative_offsets(cache.cloud, idx, x))
        err = s.abs()
        out = _newton_step(x, s, g, max_step)
        retry = torch.nonzero(err >= tol)[:, 0]
        if len(retry):
            xr = out.index_select(0, retry)
            ir = cache.index.query(xr)
            with torch.no_grad():
                sr = model.geometry(cache, xr, ir)
            idx = idx.index_copy(0, retry, ir)
            err = err.index_copy(0, retry, sr.abs())
        # Offsets at the returned points: the accepted seeds moved by less than tol since their
        # neighbours were found, so the neighbours are kept (a KD query of all seeds saved).
        return out, err, idx, relative_offsets(cache.cloud, idx, out)
    if use_prior:
        prior, g = _prior_and_grad(model, cache, x, cache.index.query(x))
        x = _newton_step(x, prior, g, max_step)
        idx = cache.index.query(x)
        with torch.no_grad():
            s = model.geometry(cache, x, idx)
        _, g = _prior_and_grad(model, cache, x, idx)
        x = _newton_step(x, s, g, max_step)
        idx = cache.index.query(x)  # reusing the last neighbours let a few seeds pass at 8 cm
        with torch.no_grad():
            rel = relative_offsets(cache.cloud, idx, x)
            s = model.geometry(cache, x, idx, rel)
        return x, s.abs(), idx, rel
    for _ in range(iterations):
        with torch.enable_grad():
            xg = x.detach().requires_grad_(True)
            s = model.sdf(cache, xg)
            (g,) = torch.autograd.grad(s.sum(), xg)
        x = _newton_step(x, s.detach(), g, max_step)
    with torch.no_grad():
        idx = cache.index.query(x)
        rel = relative_offsets(cache.cloud, idx, x)
        s = model.geometry(cache, x, idx, rel)
    return x, s.abs(), idx, rel


def _members(values: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """np.isin(values, ids) for non-negative integer ids (latent order numbers), by a lookup
    table: linear time, where isin sorts (a tenth of integrate's time once the map held 30 000
    points)."""
    if len(ids) == 0 or len(values) == 0:
        return np.zeros(len(values), bool)
    table = np.zeros(int(max(values.max(), ids.max())) + 1, bool)
    table[ids] = True
    return table[values]


class GeffBackend:
    """`perception.pointmap.MapBackend` over the GeFF field."""

    name = "geff"

    def __init__(self, config: GeffBackendConfig, dim: int, model: GeffModel | None = None) -> None:
        self.config = config
        self.device = _device(config.device)
        if model is None:
            try:
                model, _ = load_checkpoint(config.checkpoint, device=self.device)
            except CheckpointError as exc:
                raise PerceptionError(f"perception.geff.checkpoint: {exc}") from exc
        self.model = model.to(self.device).eval()
        if self.model.config.feature_dim != dim:
            raise PerceptionError(
                f"perception.geff: checkpoint {config.checkpoint} decodes "
                f"{self.model.config.feature_dim}-d features but the text encoder embeds into {dim}-d"
            )
        self.dim = dim
        self.reset()

    # -- MapBackend -------------------------------------------------------------------------------
    def reset(self) -> None:
        self.cloud = LatentCloud.empty(self.model.config.latent_dim, self.device)
        self._parts: dict[str, torch.Tensor | None] | None = None  # model.prepare_parts rows, aligned with cloud
        self._merge_size = np.zeros(0)
        self._points = np.zeros((0, 3), np.float32)
        self._features = np.zeros((0, self.dim), np.float16)
        self._resolution = np.zeros(0, np.float32)
        self._owner = np.zeros(0, np.int64)  # order id of the latent each point was decoded from
        self._next_order = 0
        self._version = 0
        self._stamp = 0.0

    def integrate(self, frame: RGBDFrame, teacher: TeacherFeatures) -> None:
        cfg = self.config
        depth = np.asarray(frame.depth, dtype=np.float32).copy()
        depth[~(depth <= cfg.max_depth)] = 0.0
        frame = RGBDFrame(
            frame.rgb,
            depth,
            frame.intrinsics,
            frame.T_world_cam,
            frame.stamp,
            frame.frame_id,
            frame.camera,
            frame.segmentation,
        )
        feats = teacher.features if self.model.config.aux_input else None
        ft = prepare_frame(frame, self.model.config, feats, latent_pixels_only=True).to(self.device)
        with torch.no_grad():
            new = self.model.encode(ft)
        if len(self.cloud) and cfg.carve:
            self._drop(self._carved(ft))
        if len(new) == 0:
            self._version += 1
            return
        n = len(new)
        new = LatentCloud(
            new.positions,
            new.latents,
            new.rotations,
            torch.arange(self._next_order, self._next_order + n, device=self.device),
            new.footprint,
        )
        self._next_order += n
        size = cfg.wrist_merge_voxel if frame.camera in cfg.wrist_cameras else cfg.merge_voxel
        with torch.no_grad():
            new_parts = self.model.prepare_parts(new)
        self._parts = (
            new_parts
            if self._parts is None or not len(self.cloud)
            else {k: None if v is None else torch.cat([self._parts[k], v]) for k, v in new_parts.items()}
        )  # type: ignore[index]
        self.cloud = self.cloud.union(new) if len(self.cloud) else new
        # `union` numbers the new latents after the newest survivor; follow it (a counter of our
        # own drifted once carving removed the newest latents, and later frames were not decoded).
        total = len(self.cloud)
        new = self.cloud.select(torch.arange(total - n, total, device=self.device))
        self._next_order = int(self.cloud.order.max().item()) + 1
        self._merge_size = np.concatenate([self._merge_size, np.full(n, size)])
        self._keep(self.cloud.merge_index(self._merge_size))
        if len(self.cloud) > cfg.max_latents:  # oldest first out
            self._keep(np.sort(np.argsort(-self.cloud.order.cpu().numpy(), kind="stable")[: cfg.max_latents]))
        self._decode_new(ft, new)
        self._version += 1
        self._stamp = float(frame.stamp)

    def point_map(self) -> PointMap:
        return PointMap(self._points, self._features, self._resolution, self._version, self._stamp)

    def memory_bytes(self) -> int:
        c = self.cloud
        latent = sum(t.numel() * t.element_size() for t in (c.positions, c.latents, c.rotations, c.order))
        return int(latent + self._points.nbytes + self._features.nbytes + self._resolution.nbytes + self._owner.nbytes)

    # -- internals ---------------------------------------------------------------------------------
    def _keep(self, index: np.ndarray) -> None:
        if len(index) == len(self.cloud):
            return
        sel = torch.as_tensor(index, device=self.device)
        self.cloud = self.cloud.select(sel)
        if self._parts is not None:
            self._parts = {k: None if v is None else v.index_select(0, sel) for k, v in self._parts.items()}
        self._merge_size = self._merge_size[index]
        live = _members(self._owner, self.cloud.order.cpu().numpy())
        if live.all():  # e.g. the dropped latents were this frame's, not decoded yet: no 24 MB copy
            return
        self._points, self._features = self._points[live], self._features[live]
        self._resolution, self._owner = self._resolution[live], self._owner[live]

    def _drop(self, mask: np.ndarray) -> None:
        if mask.any():
            self._keep(np.nonzero(~mask)[0])

    def _carved(self, ft: FrameTensors) -> np.ndarray:
        """Latents the new view sees through: in view, and in front of the measured depth by more
        than carve_margin over a 5 x 5 pixel window (edges never carve)."""
        T = ft.T_world_cam.cpu().numpy().astype(np.float64)
        p = self.cloud.positions.cpu().numpy().astype(np.float64)
        pc = (p - T[:3, 3]) @ T[:3, :3]
        K = ft.K.cpu().numpy()
        H, W = ft.hw
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.round(K[0, 0] * pc[:, 0] / z + K[0, 2])
            v = np.round(K[1, 1] * pc[:, 1] / z + K[1, 2])
        inside = (z > self.model.config.near) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        d = ft.depth.cpu().numpy()
        window = minimum_filter(np.where(d > 0, d, 0.0), size=5)
        measured = np.zeros_like(z)
        measured[inside] = window[v[inside].astype(int), u[inside].astype(int)]
        return inside & (measured > 0) & (z < measured - self.config.carve_margin)

    def _local_cache(self, around: torch.Tensor, margin: float = 0.5) -> FieldCache:
        """The field over the latents within `margin` (m) of the box around `around` (M, 3):
        every decoded point lies within a few footprints of a new latent, so its k nearest
        latents are inside. Per-latent parts are kept from integrate, only the KD-tree is built
        here (over thousands of points, not the whole map)."""
        assert self._parts is not None
        lo, hi = around.min(0).values - margin, around.max(0).values + margin
        inside = ((self.cloud.positions >= lo) & (self.cloud.positions <= hi)).all(1)
        sel = torch.nonzero(inside)[:, 0]
        return self.model.cache_from_parts(
            self.cloud.select(sel), {k: None if v is None else v.index_select(0, sel) for k, v in self._parts.items()}
        )

    def _decode_new(self, ft: FrameTensors, new: LatentCloud) -> None:
        # The frame's latents that survived merging: `union` numbered them after every older one.
        rows = torch.nonzero(self.cloud.order >= new.order.min())[:, 0]
        if len(rows) == 0:
            return
        new = self.cloud.select(rows)
        assert self._parts is not None and self._parts["geo_normal"] is not None
        cache = self._local_cache(new.positions)
        with torch.no_grad():  # normals from the kept parts, not a second run of the decoder's prepare
            normal = torch.einsum("nij,nj->ni", new.rotations, self._parts["geo_normal"][rows])
            spacing = new.footprint
        seeds = tangent_seeds(new.positions, normal, spacing).reshape(-1, 3)
        seed_spacing = spacing.repeat_interleave(9)
        points, err, idx, rel = project_to_surface(
            self.model, cache, seeds, seed_spacing, use_prior=self.model.config.proposal, tol=self.config.surface_tol
        )
        ok = err < self.config.surface_tol
        points, idx, rel = points[ok], idx[ok], rel[ok]
        owner = new.order.repeat_interleave(9)[ok]
        res = (seed_spacing / 3.0)[ok]
        with torch.no_grad():
            feats = (
                self.model.semantics(cache, points, idx, rel)
                if points.shape[0]
                else torch.zeros(0, self.dim, device=self.device)
            )
        self._points = np.concatenate([self._points, points.cpu().numpy().astype(np.float32)])
        # float16 in torch: numpy's scalar float32 -> float16 conversion took ~13 ms a frame here.
        self._features = np.concatenate([self._features, feats.to(torch.float16).cpu().numpy()])
        self._resolution = np.concatenate([self._resolution, res.cpu().numpy().astype(np.float32)])
        self._owner = np.concatenate([self._owner, owner.cpu().numpy()])


def make_backend(config: Mapping[str, Any] | None, dim: int, text: Any = None, teacher: Any = None) -> GeffBackend:
    """Entry point used by `perception.service.make_backend` for `backend: geff`."""
    return GeffBackend(GeffBackendConfig.from_mapping(config), dim)
