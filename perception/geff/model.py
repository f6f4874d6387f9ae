"""GeffModel: f_enc + g_geo + g_sem/colour + the NeuS sharpness, and rendering of rays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from perception.geff.config import GeffConfig
from perception.geff.decoders import AppearanceDecoder, FieldCache, GeometryDecoder, NeighbourIndex
from perception.geff.encoder import FrameEncoder, FrameTensors
from perception.geff.latents import LatentCloud
from perception.geff import rendering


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
        geo_z, normal, radius, shift = self.geometry.prepare(cloud.latents, cloud.footprint)
        app_z, aux = self.appearance.prepare(cloud.latents)
        return FieldCache(cloud, NeighbourIndex(cloud.positions, self.config.k_neighbours), geo_z, normal, radius,
                          shift, app_z, aux)

    def sdf(self, cache: FieldCache, x: torch.Tensor) -> torch.Tensor:
        """g_geo at world points (Q, 3) -> (Q,) m."""
        return self.geometry(cache, x, cache.index.query(x))

    def semantics(self, cache: FieldCache, x: torch.Tensor) -> torch.Tensor:
        """g_sem at world points (Q, 3) -> (Q, D)."""
        idx = cache.index.query(x)
        _, hidden, w = self.appearance(cache, x, idx)
        return self.appearance.semantics(cache, hidden, w, idx)

    def colour(self, cache: FieldCache, x: torch.Tensor) -> torch.Tensor:
        idx = cache.index.query(x)
        return self.appearance(cache, x, idx)[0]

    def render(self, cache: FieldCache, origins: torch.Tensor, dirs: torch.Tensor, t: torch.Tensor,
               appearance: bool = True, features: bool = True) -> RenderResult:
        """Volume-render rays o + t d at sorted samples t (R, S): eqs. 1, 3, 6."""
        R, S = t.shape
        pts = origins[:, None, :] + t[..., None] * dirs[:, None, :]
        sdf = self.sdf(cache, pts.reshape(-1, 3)).reshape(R, S)
        w = rendering.composite_weights(rendering.neus_alpha(sdf, self.sharpness))
        depth = rendering.render_depth(w, t, self.config.far)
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

    @torch.no_grad()
    def render_inference(self, cache: FieldCache, origins: torch.Tensor, dirs: torch.Tensor,
                         appearance: bool = False, features: bool = False, chunk: int = 2048) -> RenderResult:
        """Coarse uniform samples, then importance samples from their weights (hierarchical)."""
        cfg = self.config
        parts: list[RenderResult] = []
        for s in range(0, origins.shape[0], chunk):
            o, d = origins[s:s + chunk], dirs[s:s + chunk]
            t = rendering.uniform_samples(o.shape[0], cfg.near, cfg.far, cfg.coarse_samples, o.device)
            pts = o[:, None, :] + t[..., None] * d[:, None, :]
            sdf = self.sdf(cache, pts.reshape(-1, 3)).reshape(t.shape)
            w = rendering.composite_weights(rendering.neus_alpha(sdf, self.sharpness))
            fine = rendering.sample_pdf(t, w, cfg.fine_samples)
            t_all, _ = torch.sort(torch.cat([t, fine], dim=1), dim=1)
            parts.append(self.render(cache, o, d, t_all, appearance, features))
        cat = lambda name: None if getattr(parts[0], name) is None else torch.cat([getattr(p, name) for p in parts])  # noqa: E731
        return RenderResult(cat("depth"), cat("colour"), cat("features"), cat("acc"), cat("t"), cat("sdf"), cat("points"))
