"""GeffModel: f_enc + g_geo + g_sem/colour + the NeuS sharpness, and rendering of rays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from perception.geff import rendering
from perception.geff.config import GeffConfig
from perception.geff.decoders import AppearanceDecoder, FieldCache, GeometryDecoder, NeighbourIndex
from perception.geff.encoder import FrameEncoder, FrameTensors
from perception.geff.latents import LatentCloud


@dataclass
class RenderResult:
    """Per ray: depth (R,) z-depth m; colour (R, 3) or None; features (R, D) or None;
    acc (R,) accumulated opacity; t (R, S) samples; sdf (R, S) at the samples; points (R, S, 3)."""

    depth: torch.Tensor
    colour: torch.Tensor | None
    features: torch.Tensor | None
    acc: torch.Tensor
    t: torch.Tensor
    sdf: torch.Tensor
    points: torch.Tensor


class GeffModel(nn.Module):
    """The GeFF field. Encode frames into a LatentCloud, `prepare` it once, then decode/render."""

    def __init__(self, config: GeffConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = FrameEncoder(config)
        self.geometry = GeometryDecoder(config)
        self.appearance = AppearanceDecoder(config)
        self.log_sharpness = nn.Parameter(torch.tensor(float(np.log(config.init_sharpness))))

    @property
    def sharpness(self) -> torch.Tensor:
        """NeuS s (1/m), learnable."""
        return self.log_sharpness.exp()

    @property
    def device(self) -> torch.device:
        return self.log_sharpness.device

    def encode(self, ft: FrameTensors, jitter: torch.Generator | None = None) -> LatentCloud:
        return self.encoder(ft.to(self.device), jitter)

    def prepare(self, cloud: LatentCloud) -> FieldCache:
        """Per-latent decoder inputs and the neighbour index of a scene latent."""
        return self.cache_from_parts(cloud, self.prepare_parts(cloud))

    def prepare_parts(self, cloud: LatentCloud) -> dict[str, torch.Tensor | None]:
        """The per-latent part of `prepare` (row i belongs to latent i): what an incremental map
        computes once per new latent and keeps (`perception.geff.backend`)."""
        geo_z, normal, radius, shift, cut = self.geometry.prepare(cloud.latents, cloud.footprint)
        app_z, aux = self.appearance.prepare(cloud.latents)
        return {
            "geo_z": geo_z,
            "geo_normal": normal,
            "geo_radius": radius,
            "geo_shift": shift,
            "geo_cut": cut,
            "app_z": app_z,
            "sem_aux": aux,
        }

    def cache_from_parts(self, cloud: LatentCloud, parts: dict[str, torch.Tensor | None]) -> FieldCache:
        """A FieldCache from per-latent parts aligned with `cloud` (builds the KD-tree)."""
        return FieldCache(cloud, NeighbourIndex(cloud.positions, self.config.k_neighbours), **parts)  # type: ignore[arg-type]

    def sdf(self, cache: FieldCache, x: torch.Tensor) -> torch.Tensor:
        """g_geo at world points (Q, 3) -> (Q,) m."""
        return self.geometry(cache, x, cache.index.query(x))

    def semantics(
        self, cache: FieldCache, x: torch.Tensor, idx: torch.Tensor | None = None, rel: torch.Tensor | None = None
    ) -> torch.Tensor:
        """g_sem at world points (Q, 3) -> (Q, D); `idx` (Q, k): their neighbours, and `rel`
        (Q, k, 3) their offsets (`decoders.relative_offsets`), if known."""
        idx = cache.index.query(x) if idx is None else idx
        _, hidden, w = self.appearance(cache, x, idx, rel)
        return self.appearance.semantics(cache, hidden, w, idx)

    def colour(self, cache: FieldCache, x: torch.Tensor) -> torch.Tensor:
        idx = cache.index.query(x)
        return self.appearance(cache, x, idx)[0]

    def render(
        self,
        cache: FieldCache,
        origins: torch.Tensor,
        dirs: torch.Tensor,
        t: torch.Tensor,
        appearance: bool = True,
        features: bool = True,
        background: torch.Tensor | None = None,
    ) -> RenderResult:
        """Volume-render rays o + t d at sorted samples t (R, S): eqs. 1, 3, 6. Opacity left at
        the end of a ray goes to `background` (R,) m, or to config.far."""
        R, S = t.shape
        pts = origins[:, None, :] + t[..., None] * dirs[:, None, :]
        sdf = self.sdf(cache, pts.reshape(-1, 3)).reshape(R, S)
        return self._composite(cache, t, pts, sdf, appearance, features, background)

    def _composite(
        self,
        cache: FieldCache,
        t: torch.Tensor,
        pts: torch.Tensor,
        sdf: torch.Tensor,
        appearance: bool,
        features: bool,
        background: torch.Tensor | None,
    ) -> RenderResult:
        """Eqs. 5, 6, 1, 3 from the SDF at sorted samples t (R, S) at points pts (R, S, 3)."""
        R, S = t.shape
        w = rendering.composite_weights(rendering.neus_alpha(sdf, self.sharpness))
        depth = rendering.render_depth(w, t, self.config.far if background is None else background)
        colour = feats = None
        if appearance or features:
            mids = 0.5 * (pts[:, 1:] + pts[:, :-1]).reshape(-1, 3)
            idx = cache.index.query(mids)
            c, hidden, a = self.appearance(cache, mids, idx)
            colour = (w[..., None] * c.reshape(R, S - 1, 3)).sum(1)
            if features:
                feats = self.appearance.sem_out((w[..., None] * hidden.reshape(R, S - 1, -1)).sum(1))
                if cache.sem_aux is not None:
                    k = idx.shape[1]
                    ray_w = (w.reshape(R, S - 1, 1) * a.reshape(R, S - 1, k)).reshape(R, -1)
                    dense = torch.zeros(R, len(cache.cloud), device=t.device, dtype=ray_w.dtype)
                    dense.scatter_add_(1, idx.reshape(R, -1), ray_w)
                    feats = feats + dense @ cache.sem_aux
        return RenderResult(depth, colour, feats, w.sum(1), t, sdf, pts)

    def _render_bounded(
        self,
        cache: FieldCache,
        o: torch.Tensor,
        d: torch.Tensor,
        lo: torch.Tensor,
        hi: torch.Tensor,
        appearance: bool,
        features: bool,
    ) -> RenderResult:
        """Bounded rays: the patch prior (`GeometryDecoder.prior`) at bounded_samples in [lo, hi]
        proposes where the surface is; the full g_geo is evaluated only at bounded_fine_samples
        drawn there (the proposal's weights, spread over the neighbouring intervals too, so a
        surface the correction moved by up to one interval is still sampled), and eqs. 5-6 are
        computed over those. Leftover opacity goes to hi."""
        cfg = self.config
        t = rendering.uniform_between(lo, hi, cfg.bounded_samples)
        pts = o[:, None, :] + t[..., None] * d[:, None, :]
        flat = pts.reshape(-1, 3)
        prior = self.geometry.prior(cache, flat, cache.index.query(flat)).reshape(t.shape)
        w = rendering.composite_weights(rendering.neus_alpha(prior, self.sharpness))
        spread = w.clone()
        spread[:, 1:] += 0.5 * w[:, :-1]
        spread[:, :-1] += 0.5 * w[:, 1:]
        fine = rendering.sample_pdf(t, spread, cfg.bounded_fine_samples)
        fine_pts = o[:, None, :] + fine[..., None] * d[:, None, :]
        sdf = self.sdf(cache, fine_pts.reshape(-1, 3)).reshape(fine.shape)
        return self._composite(cache, fine, fine_pts, sdf, appearance, features, hi)

    def ray_bounds(
        self,
        cache: FieldCache,
        K: torch.Tensor,
        T_world_cam: torch.Tensor,
        hw: tuple[int, int],
        rows: torch.Tensor,
        cols: torch.Tensor,
        hard_silhouettes: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-ray sampling range (lo, hi) (R,) m for pixels of a view: the depth range of the
        latent patches covering the pixel, widened by `bound_margin` (m) plus 2 % of the depth;
        [near, far] where no patch covers the pixel. See `rendering.latent_depth_bounds`.

        hard_silhouettes (inference only; training samples the soft range): where the covering
        patches span a depth jump (more than 0.25 m and 10 % of the nearest, the diagnostics'
        discontinuity), the ray samples only within `bound_margin` + 2 % of the depth of the
        latent whose projected centre is nearest the pixel (`rendering.nearest_latent_depth`):
        a hard choice of the surface at an edge, where the soft union let a dilated foreground
        patch win (or a hole let the background through). It assumes that latent is visible
        in the rendered view: true for the view the latents came from (Table III) and views
        near it; not validated for views where occlusion changes."""
        cfg = self.config
        extent = cache.geo_radius + cache.geo_shift.norm(dim=-1)
        splats = rendering.latent_splats(cache.cloud.positions, extent, K, T_world_cam, hw)
        zmin, zmax = rendering.depth_range_of(splats, hw)
        lo, hi = zmin[rows, cols], zmax[rows, cols]
        covered = hi > 0
        jump = covered & (hi - lo > torch.clamp(0.1 * lo, min=0.25))
        hard = hard_silhouettes and bool(jump.any())
        if hard:
            zn = rendering.nearest_depth_of(splats, hw)[rows, cols]
        lo = torch.where(
            covered, (lo - cfg.bound_margin - 0.02 * lo).clamp_min(cfg.near), torch.full_like(lo, cfg.near)
        )
        hi = torch.where(covered, (hi + cfg.bound_margin + 0.02 * hi).clamp_max(cfg.far), torch.full_like(hi, cfg.far))
        if hard:
            margin = cfg.bound_margin + 0.02 * zn
            lo = torch.where(jump, torch.maximum(lo, zn - margin), lo)
            hi = torch.where(jump, torch.minimum(hi, zn + margin), hi)
        return lo, hi

    @torch.no_grad()
    def render_inference(
        self,
        cache: FieldCache,
        origins: torch.Tensor,
        dirs: torch.Tensor,
        appearance: bool = False,
        features: bool = False,
        chunk: int = 512,
        bounds: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> RenderResult:
        """Coarse uniform samples, then importance samples from their weights (hierarchical).

        Without bounds: config.coarse_samples in [near, far], leftover opacity at far. With
        per-ray bounds (lo, hi) (R,) m (`ray_bounds`): config.bounded_samples in [lo, hi],
        leftover opacity at hi (a ray through a hole sees the farthest surface latents put there);
        with config.proposal the coarse pass uses the patch prior (`_render_bounded`).
        The coarse samples' SDF is reused for the final composite (only the importance samples
        are evaluated again); chunks are small so the per-neighbour activations stay in cache
        (a 4096-ray chunk made the MLP memory-bound, 3x slower).
        """
        cfg = self.config
        parts: list[RenderResult] = []
        for s in range(0, origins.shape[0], chunk):
            o, d = origins[s : s + chunk], dirs[s : s + chunk]
            if bounds is not None and cfg.proposal:
                parts.append(
                    self._render_bounded(
                        cache, o, d, bounds[0][s : s + chunk], bounds[1][s : s + chunk], appearance, features
                    )
                )
                continue
            if bounds is None:
                t = rendering.uniform_samples(o.shape[0], cfg.near, cfg.far, cfg.coarse_samples, o.device)
                background = None
            else:  # bounded, full g_geo at the coarse samples too (models trained without a proposal loss)
                lo, hi = bounds[0][s : s + chunk], bounds[1][s : s + chunk]
                t = rendering.uniform_between(lo, hi, cfg.bounded_samples)
                background = hi
            pts = o[:, None, :] + t[..., None] * d[:, None, :]
            sdf = self.sdf(cache, pts.reshape(-1, 3)).reshape(t.shape)
            w = rendering.composite_weights(rendering.neus_alpha(sdf, self.sharpness))
            fine = rendering.sample_pdf(t, w, cfg.fine_samples if bounds is None else cfg.bounded_fine_samples)
            fine_pts = o[:, None, :] + fine[..., None] * d[:, None, :]
            fine_sdf = self.sdf(cache, fine_pts.reshape(-1, 3)).reshape(fine.shape)
            t_all, order = torch.sort(torch.cat([t, fine], dim=1), dim=1)
            sdf_all = torch.cat([sdf, fine_sdf], dim=1).gather(1, order)
            pts_all = torch.cat([pts, fine_pts], dim=1).gather(1, order[..., None].expand(-1, -1, 3))
            parts.append(self._composite(cache, t_all, pts_all, sdf_all, appearance, features, background))
        cat = lambda name: None if getattr(parts[0], name) is None else torch.cat([getattr(p, name) for p in parts])  # noqa: E731
        return RenderResult(
            cat("depth"), cat("colour"), cat("features"), cat("acc"), cat("t"), cat("sdf"), cat("points")
        )
