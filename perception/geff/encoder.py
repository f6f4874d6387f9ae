"""f_enc: one posed RGB-D frame (plus the teacher's 2D features) -> at most M latent points.

The trainable part (f_hat_enc) is a small two-scale CNN over RGB, depth, a validity mask and the
per-pixel ray direction (so it can read surface orientation off the depth). Latents are its
features at a grid of pixels with valid depth, concatenated with the teacher's features there
(paper eq. 4, `aux_input`), and placed in the world by back-projecting the depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from drivers.camera import RGBDFrame
from perception.geff.config import GeffConfig
from perception.geff.latents import LatentCloud

DEPTH_SCALE = 4.0  # m; depth is divided by this before entering the CNN


@dataclass(frozen=True)
class FrameTensors:
    """A frame at the model's working resolution, as tensors.

    rgb (3, H, W) in [0, 1]; depth (H, W) m, 0 where invalid; features (D, H, W) teacher
    features or None; K (3, 3) intrinsics at this resolution; T_world_cam (4, 4);
    grid_features (G, D): the teacher features at the unjittered latent grid pixels only
    (`grid_pixels` order), or None (`prepare_frame(..., latent_pixels_only=True)`).
    """

    rgb: torch.Tensor
    depth: torch.Tensor
    features: torch.Tensor | None
    K: torch.Tensor
    T_world_cam: torch.Tensor
    grid_features: torch.Tensor | None = None

    @property
    def hw(self) -> tuple[int, int]:
        return int(self.depth.shape[0]), int(self.depth.shape[1])

    def to(self, device: torch.device | str) -> "FrameTensors":
        return FrameTensors(
            self.rgb.to(device),
            self.depth.to(device),
            None if self.features is None else self.features.to(device),
            self.K.to(device),
            self.T_world_cam.to(device),
            None if self.grid_features is None else self.grid_features.to(device),
        )


def prepare_frame(
    frame: RGBDFrame, config: GeffConfig, features: np.ndarray | None = None, latent_pixels_only: bool = False
) -> FrameTensors:
    """Resize a frame (and optional H' x W' x D teacher features) to the working resolution.

    Colour is area-averaged; depth takes the nearest pixel so edges do not blend into
    phantom surfaces; NaN / non-positive depth becomes 0 (invalid). Teacher features are
    bilinear; with `latent_pixels_only` they are computed only at the (unjittered) latent grid
    pixels, the only ones `FrameEncoder` reads, and returned as `grid_features` (G, D) with
    `features` None (the backend: resizing all 384 channels was a third of its integrate time,
    and filling, writing and reading a dense (D, H, W) tensor for 494 pixels another 7 ms).
    """
    H, W = config.image_height, config.image_width
    h, w = frame.depth.shape
    if frame.rgb.shape[:2] != (h, w):
        raise ValueError(f"frame {frame.frame_id}: rgb {frame.rgb.shape} and depth {frame.depth.shape} differ in size")
    rgb = torch.as_tensor(np.ascontiguousarray(frame.rgb), dtype=torch.float32).permute(2, 0, 1) / 255.0
    rgb = F.interpolate(rgb[None], size=(H, W), mode="area")[0]
    depth = np.nan_to_num(np.asarray(frame.depth, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    depth[depth < 0] = 0.0
    rows = np.minimum(((np.arange(H) + 0.5) * h / H).astype(np.int64), h - 1)
    cols = np.minimum(((np.arange(W) + 0.5) * w / W).astype(np.int64), w - 1)
    depth_t = torch.as_tensor(depth[np.ix_(rows, cols)])
    feats = grid_feats = None
    if features is not None:
        f = np.asarray(features, dtype=np.float32)
        if f.ndim != 3 or f.shape[2] != config.feature_dim:
            raise ValueError(f"frame {frame.frame_id}: teacher features {f.shape} must be H x W x {config.feature_dim}")
        ft = torch.as_tensor(f).permute(2, 0, 1)[None]
        if latent_pixels_only:
            r, c = grid_pixels((H, W), config.max_latents)
            # grid_sample with align_corners=False is the same bilinear map as F.interpolate's.
            grid = torch.stack([(c.float() + 0.5) / W * 2 - 1, (r.float() + 0.5) / H * 2 - 1], dim=-1)
            grid_feats = F.grid_sample(
                ft, grid[None, None], mode="bilinear", padding_mode="border", align_corners=False
            )[0, :, 0].T
        else:
            feats = F.interpolate(ft, size=(H, W), mode="bilinear", align_corners=False)[0]
    intr = frame.intrinsics
    sx, sy = W / w, H / h
    K = torch.tensor(
        [
            [intr.fx * sx, 0.0, (intr.cx + 0.5) * sx - 0.5],
            [0.0, intr.fy * sy, (intr.cy + 0.5) * sy - 0.5],
            [0.0, 0.0, 1.0],
        ],
        dtype=torch.float32,
    )
    T = torch.as_tensor(np.asarray(frame.T_world_cam, dtype=np.float64), dtype=torch.float32)
    return FrameTensors(rgb, depth_t, feats, K, T, grid_feats)


def pixel_rays(K: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor) -> torch.Tensor:
    """Camera-frame ray directions with z = 1 (so the ray parameter is z-depth), (N, 3)."""
    x = (cols.float() - K[0, 2]) / K[0, 0]
    y = (rows.float() - K[1, 2]) / K[1, 1]
    return torch.stack([x, y, torch.ones_like(x)], dim=-1)


def grid_shape(hw: tuple[int, int], count: int) -> tuple[int, int]:
    """(rows, cols) of the largest grid with the image's aspect ratio and at most `count` cells."""
    H, W = hw
    gw = max(1, int(np.floor(np.sqrt(count * W / H))))
    gh = max(1, min(H, count // gw))
    return gh, max(1, min(gw, W, count // gh))


def grid_pixels(
    hw: tuple[int, int], count: int, jitter: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """A regular grid of at most `count` pixels covering the image with its aspect ratio.

    With a generator, the grid is shifted by a random sub-cell offset (training augmentation).
    """
    H, W = hw
    gh, gw = grid_shape(hw, count)
    off = torch.rand(2, generator=jitter) if jitter is not None else torch.full((2,), 0.5)
    r = ((torch.arange(gh) + off[0]) * H / gh).long().clamp(0, H - 1)
    c = ((torch.arange(gw) + off[1]) * W / gw).long().clamp(0, W - 1)
    rr, cc = torch.meshgrid(r, c, indexing="ij")
    return rr.reshape(-1), cc.reshape(-1)


class FrameEncoder(nn.Module):
    """f_enc. `forward(frame_tensors) -> LatentCloud` with at most config.max_latents points."""

    def __init__(self, config: GeffConfig) -> None:
        super().__init__()
        self.config = config
        c = config.cnn_channels
        self.stem = nn.Sequential(nn.Conv2d(7, 32, 3, padding=1), nn.ReLU(), nn.Conv2d(32, 32, 3, padding=1), nn.ReLU())
        self.down = nn.Sequential(
            nn.Conv2d(32, 64, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, padding=2, dilation=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, padding=1),
            nn.ReLU(),
        )
        # The head runs only at the sampled pixels (a per-pixel MLP): most of the CNN's cost would
        # otherwise go to features nobody reads.
        self.head = nn.Sequential(nn.Linear(96, 64), nn.ReLU(), nn.Linear(64, c))

    def trunk(self, ft: FrameTensors) -> torch.Tensor:
        """(96, H, W) two-scale features the head reads at the latent pixels."""
        H, W = ft.hw
        rows, cols = torch.meshgrid(
            torch.arange(H, device=ft.depth.device), torch.arange(W, device=ft.depth.device), indexing="ij"
        )
        d = pixel_rays(ft.K, rows.reshape(-1), cols.reshape(-1)).reshape(H, W, 3).permute(2, 0, 1)[:2]
        valid = (ft.depth > 0).float()
        x = torch.cat([ft.rgb, (ft.depth / DEPTH_SCALE)[None], valid[None], d], dim=0)[None]
        s = self.stem(x)
        u = F.interpolate(self.down(s), size=(H, W), mode="bilinear", align_corners=False)
        return torch.cat([s, u], dim=1)[0]

    def feature_map(self, ft: FrameTensors) -> torch.Tensor:
        """f_hat_enc at every pixel, (C, H, W) (for inspection; `forward` samples first)."""
        t = self.trunk(ft)
        return self.head(t.flatten(1).T).T.reshape(-1, *ft.hw)

    def forward(self, ft: FrameTensors, jitter: torch.Generator | None = None) -> LatentCloud:
        rows, cols = grid_pixels(ft.hw, self.config.max_latents, jitter)
        rows, cols = rows.to(ft.depth.device), cols.to(ft.depth.device)
        z = ft.depth[rows, cols]
        ok = z > 0
        rows, cols, z = rows[ok], cols[ok], z[ok]
        latent = self.head(self.trunk(ft)[:, rows, cols].T)
        if self.config.aux_input:
            if ft.features is not None:
                aux = ft.features[:, rows, cols].T
            elif ft.grid_features is not None and jitter is None:  # same grid, same order
                aux = ft.grid_features[ok]
            else:
                raise ValueError(
                    "FrameEncoder: aux_input is on but the frame has no teacher features"
                    + (" (only at the unjittered grid)" if ft.grid_features is not None else "")
                )
            latent = torch.cat([latent, aux], dim=1)
        p_cam = pixel_rays(ft.K, rows, cols) * z[:, None]
        R, t = ft.T_world_cam[:3, :3], ft.T_world_cam[:3, 3]
        positions = p_cam @ R.T + t
        n = positions.shape[0]
        return LatentCloud(
            positions,
            latent,
            R.expand(n, 3, 3).contiguous(),
            torch.zeros(n, dtype=torch.int64, device=positions.device),
            self.footprint(ft, rows, cols, z),
        )

    def footprint(self, ft: FrameTensors, rows: torch.Tensor, cols: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Surface spacing (m) between neighbouring latent pixels: depth x grid stride / focal,
        stretched by 1 / cos(incidence) from the depth image's normal (at most 4x), so patches on
        floors seen at grazing angles still meet."""
        gh, gw = grid_shape(ft.hw, self.config.max_latents)
        stride = 0.5 * (ft.hw[0] / gh / ft.K[1, 1] + ft.hw[1] / gw / ft.K[0, 0])  # m per m of depth
        n = depth_normals(ft)[rows, cols]
        view = torch.nn.functional.normalize(pixel_rays(ft.K, rows, cols), dim=-1)
        cos = (n * view).sum(-1).abs().where(n.norm(dim=-1) > 0.5, torch.ones_like(z))
        return z * stride / cos.clamp_min(0.25)


def _one_sided(p: torch.Tensor, dim: int) -> torch.Tensor:
    """Per pixel, the forward or backward difference along `dim`, whichever changes depth less:
    at a depth discontinuity that is the side on the pixel's own surface."""
    fwd = torch.zeros_like(p)
    bwd = torch.zeros_like(p)
    if dim == 1:
        fwd[:, :-1] = p[:, 1:] - p[:, :-1]
        bwd[:, 1:] = p[:, 1:] - p[:, :-1]
    else:
        fwd[:-1] = p[1:] - p[:-1]
        bwd[1:] = p[1:] - p[:-1]
    use_fwd = (fwd[..., 2].abs() < bwd[..., 2].abs()) & (fwd.abs().sum(-1) > 0) | (bwd.abs().sum(-1) == 0)
    return torch.where(use_fwd[..., None], fwd, bwd)


def depth_normals(ft: FrameTensors) -> torch.Tensor:
    """(H, W, 3) camera-frame unit normals from depth (one-sided differences, so edges keep
    their own surface's normal; zeros where depth is missing)."""
    H, W = ft.hw
    rows, cols = torch.meshgrid(
        torch.arange(H, device=ft.depth.device), torch.arange(W, device=ft.depth.device), indexing="ij"
    )
    p = pixel_rays(ft.K, rows.reshape(-1), cols.reshape(-1)).reshape(H, W, 3) * ft.depth[..., None]
    n = F.normalize(torch.cross(_one_sided(p, 1), _one_sided(p, 0), dim=-1), dim=-1)
    return torch.where((ft.depth > 0)[..., None], n, torch.zeros_like(n))
