"""Rays and NeuS-style volume rendering (paper eqs. 1, 3, 5, 6).

Ray directions have camera z = 1, so the ray parameter t is z-depth (m) and rendered depth
compares directly with depth images. Opacity per interval [t_i, t_{i+1}] follows eq. 5:
alpha_i = max((Phi_s(s_i) - Phi_s(s_{i+1})) / Phi_s(s_i), 0), Phi_s a sigmoid with learnable
sharpness s; weights w_i = T_i alpha_i with T_i = prod_{j<i} (1 - alpha_j). Whatever opacity is
left at the end of the ray is assigned to `far`, so an empty ray reads as far away.
"""

from __future__ import annotations

import torch

from perception.geff.encoder import FrameTensors, pixel_rays


def frame_rays(ft: FrameTensors, rows: torch.Tensor, cols: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """World-frame ray origins (R, 3) and z = 1 directions (R, 3) for pixels (rows, cols)."""
    d_cam = pixel_rays(ft.K, rows, cols)
    R, t = ft.T_world_cam[:3, :3], ft.T_world_cam[:3, 3]
    return t.expand(d_cam.shape[0], 3), d_cam @ R.T


def neus_alpha(sdf: torch.Tensor, sharpness: torch.Tensor) -> torch.Tensor:
    """(R, S) signed distances at sorted samples -> (R, S-1) interval opacities (eq. 5)."""
    phi = torch.sigmoid(sdf * sharpness)
    prev, nxt = phi[:, :-1], phi[:, 1:]
    return ((prev - nxt) / prev.clamp_min(1e-5)).clamp(0.0, 1.0)


def composite_weights(alpha: torch.Tensor) -> torch.Tensor:
    """w_i = T_i alpha_i with T_i = prod_{j<i}(1 - alpha_j), (R, S-1)."""
    ones = torch.ones_like(alpha[:, :1])
    trans = torch.cumprod(torch.cat([ones, 1.0 - alpha + 1e-7], dim=1), dim=1)[:, :-1]
    return trans * alpha


def render_depth(weights: torch.Tensor, t: torch.Tensor, far: float | torch.Tensor) -> torch.Tensor:
    """Eq. 6: expected z-depth over interval midpoints, leftover opacity at `far` (m; one value
    or one per ray), (R,)."""
    mids = 0.5 * (t[:, 1:] + t[:, :-1])
    acc = weights.sum(1)
    return (weights * mids).sum(1) + (1.0 - acc).clamp_min(0.0) * far


def uniform_samples(
    n_rays: int,
    near: float,
    far: float,
    count: int,
    device: torch.device | str,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """(R, count) sorted samples in [near, far]; stratified-random with a generator."""
    edges = torch.linspace(near, far, count + 1, device=device)
    lo, width = edges[:-1], edges[1:] - edges[:-1]
    if generator is None:
        u = torch.full((n_rays, count), 0.5, device=device)
    else:
        u = torch.rand(n_rays, count, generator=generator).to(device)
    return lo + width * u


def sample_pdf(t: torch.Tensor, weights: torch.Tensor, count: int) -> torch.Tensor:
    """Importance samples (R, count) from piecewise-constant weights over intervals of t.

    Deterministic (evenly spaced quantiles): used at inference, where repeatability matters.
    """
    pdf = (weights + 1e-5) / (weights + 1e-5).sum(1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[:, :1]), torch.cumsum(pdf, 1)], dim=1)
    u = ((torch.arange(count, device=t.device) + 0.5) / count).expand(t.shape[0], count).contiguous()
    idx = torch.searchsorted(cdf, u, right=True).clamp(1, t.shape[1] - 1)
    c0, c1 = cdf.gather(1, idx - 1), cdf.gather(1, idx)
    t0, t1 = t.gather(1, idx - 1), t.gather(1, idx)
    frac = (u - c0) / (c1 - c0).clamp_min(1e-8)
    return t0 + frac * (t1 - t0)


def uniform_between(
    lo: torch.Tensor, hi: torch.Tensor, count: int, generator: torch.Generator | None = None
) -> torch.Tensor:
    """(R, count) sorted samples between per-ray bounds lo, hi (R,) m; midpoints of `count`
    equal intervals, or stratified-random with a generator."""
    if generator is None:
        u = (torch.arange(count, device=lo.device, dtype=lo.dtype) + 0.5).expand(lo.shape[0], count)
    else:
        u = torch.arange(count, dtype=lo.dtype) + torch.rand(lo.shape[0], count, generator=generator, dtype=lo.dtype)
        u = u.to(lo.device)
    return lo[:, None] + (hi - lo)[:, None] * (u / count)


def latent_splats(
    positions: torch.Tensor,
    extent: torch.Tensor,
    K: torch.Tensor,
    T_world_cam: torch.Tensor,
    hw: tuple[int, int],
    max_px: int = 8,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Every (latent, covered pixel) pair of the splats: flat pixel index, the latent's z-depth
    (m) and the pixel's distance (px) from the latent's projected centre, each (pairs,)."""
    H, W = hw
    dev = positions.device
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    pc = (positions - t) @ R
    z = pc[:, 2]
    front = z > 1e-3
    pc, z, extent = pc[front], z[front], extent[front]
    u = K[0, 0] * pc[:, 0] / z + K[0, 2]
    v = K[1, 1] * pc[:, 1] / z + K[1, 2]
    r = torch.clamp(torch.ceil(extent * K[0, 0] / z), 1, max_px)
    rmax = int(r.max().item()) if r.numel() else 1
    off = torch.arange(-rmax, rmax + 1, device=dev, dtype=pc.dtype)
    du, dv = torch.meshgrid(off, off, indexing="ij")
    du, dv = du.reshape(1, -1), dv.reshape(1, -1)
    keep = (du.abs() <= r[:, None]) & (dv.abs() <= r[:, None])
    cu = torch.round(u)[:, None] + du  # round the centre, not each pixel (half-to-even would skip some)
    cv = torch.round(v)[:, None] + dv
    keep &= (cu >= 0) & (cu < W) & (cv >= 0) & (cv < H)
    flat = (cv * W + cu)[keep].long()
    zz = z[:, None].expand_as(keep)[keep]
    dist = torch.hypot(cu - u[:, None], cv - v[:, None])[keep]
    return flat, zz, dist


def latent_depth_bounds(
    positions: torch.Tensor,
    extent: torch.Tensor,
    K: torch.Tensor,
    T_world_cam: torch.Tensor,
    hw: tuple[int, int],
    max_px: int = 8,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per pixel of a view, the z-depth range (m) of the latent patches that cover it.

    Each latent (world position (N, 3), patch extent (N,) m: radius plus centre shift) is
    projected into the camera (K at the view's resolution hw, T_world_cam 4x4) and splatted as
    a square of half-size extent * f / z pixels (at most max_px). Returns (zmin, zmax), each
    (H, W); pixels no patch covers get zmin = +inf, zmax = 0. Rendering samples only inside this
    range: the field can only have surfaces where latents are.
    """
    return depth_range_of(latent_splats(positions, extent, K, T_world_cam, hw, max_px), hw)


def depth_range_of(
    splats: tuple[torch.Tensor, torch.Tensor, torch.Tensor], hw: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """(zmin, zmax) of `latent_depth_bounds` from splats already computed (`latent_splats`)."""
    H, W = hw
    flat, zz, _ = splats
    zmin = torch.full((H * W,), float("inf"), device=zz.device, dtype=zz.dtype)
    zmax = torch.zeros(H * W, device=zz.device, dtype=zz.dtype)
    zmin.scatter_reduce_(0, flat, zz, reduce="amin")
    zmax.scatter_reduce_(0, flat, zz, reduce="amax")
    return zmin.reshape(H, W), zmax.reshape(H, W)


def nearest_latent_depth(
    positions: torch.Tensor,
    extent: torch.Tensor,
    K: torch.Tensor,
    T_world_cam: torch.Tensor,
    hw: tuple[int, int],
    max_px: int = 8,
) -> torch.Tensor:
    """Per pixel, the z-depth (m) of the covering latent whose projected centre is nearest the
    pixel (the nearer one at a tie); +inf where no patch covers it. Splats as
    `latent_depth_bounds`. (H, W)."""
    return nearest_depth_of(latent_splats(positions, extent, K, T_world_cam, hw, max_px), hw)


def nearest_depth_of(splats: tuple[torch.Tensor, torch.Tensor, torch.Tensor], hw: tuple[int, int]) -> torch.Tensor:
    """`nearest_latent_depth` from splats already computed (`latent_splats`)."""
    H, W = hw
    flat, zz, dist = splats
    inf = torch.full((H * W,), float("inf"), device=zz.device, dtype=zz.dtype)
    dmin = inf.clone().scatter_reduce_(0, flat, dist, reduce="amin")
    win = dist <= dmin[flat]
    return inf.scatter_reduce_(0, flat[win], zz[win], reduce="amin").reshape(H, W)
