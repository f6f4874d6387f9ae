"""The training objective L = l1 L_col + l2 L_depth + l3 L_sdf + l4 L_eik + l5 L_feat (paper).

SDF supervision follows iSDF: along a training ray with measured depth D, a sample at t has the
bound b = (D - t) |d| cos(theta), the distance to the measured surface along the ray projected
on the surface normal (from the depth image). Within `trunc` of the surface the SDF should equal
b (L1); in front of that band it should lie in [0, b]. The Eikonal term asks |grad s| = 1.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from perception.geff.encoder import depth_normals  # noqa: F401  (re-exported: the losses' geometry)


def sdf_loss(
    sdf: torch.Tensor, t: torch.Tensor, depth: torch.Tensor, scale: torch.Tensor, trunc: float = 0.1
) -> torch.Tensor:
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
