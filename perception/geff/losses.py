"""The training objective L = l1 L_col + l2 L_depth + l3 L_sdf + l4 L_eik + l5 L_feat (paper).

SDF supervision follows iSDF: along a training ray with measured depth D, a sample at t has the
bound b = (D - t) |d| cos(theta), the distance to the measured surface along the ray projected
on the surface normal (from the depth image). Within `trunc` of the surface the SDF should equal
b (L1); in front of that band it should lie in [0, b]. The Eikonal term asks |grad s| = 1.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from perception.geff.encoder import FrameTensors, pixel_rays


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
    rows, cols = torch.meshgrid(torch.arange(H, device=ft.depth.device), torch.arange(W, device=ft.depth.device), indexing="ij")
    p = pixel_rays(ft.K, rows.reshape(-1), cols.reshape(-1)).reshape(H, W, 3) * ft.depth[..., None]
    n = F.normalize(torch.cross(_one_sided(p, 1), _one_sided(p, 0), dim=-1), dim=-1)
    return torch.where((ft.depth > 0)[..., None], n, torch.zeros_like(n))


def sdf_loss(sdf: torch.Tensor, t: torch.Tensor, depth: torch.Tensor, scale: torch.Tensor,
             trunc: float = 0.1) -> torch.Tensor:
    """iSDF-style bound loss. sdf, t: (R, S); depth, scale: (R,) with scale = |d| cos(theta)."""
    b = (depth[:, None] - t) * scale[:, None]
    near = b.abs() < trunc
    free = b >= trunc
    near_term = (sdf - b).abs()[near]
    free_term = (F.relu(sdf - b) + F.relu(-sdf))[free]
    n = near_term.numel() + free_term.numel()
    return (near_term.sum() + free_term.sum()) / max(n, 1)


def eikonal_loss(grad: torch.Tensor) -> torch.Tensor:
    """(Q, 3) SDF gradients -> mean (|g| - 1)^2."""
    return ((grad.norm(dim=-1) - 1.0) ** 2).mean()


def feature_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Squared L2 distance per ray between rendered and teacher features, averaged."""
    return ((pred - target) ** 2).sum(-1).mean()
