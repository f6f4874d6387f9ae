"""Why a rendered depth ray is far off: classify large-error rays by cause.

Used by `geff bench geff --breakdown` and by docs/geff.md's error table. A ray is "large" when
|rendered - measured| > `threshold` (m). Causes, in the order they are assigned (a ray gets the
first that applies; `overlap` counts every cause that applies):

- silhouette_front: within one latent-grid stride of a depth discontinuity, and rendered in
  front of the measured surface (a foreground patch dilated past its silhouette);
- silhouette_behind: near a discontinuity, rendered behind (a hole at the edge of a patch);
- grazing: the measured surface is seen at more than ~73 degrees from its normal (cos < 0.3): a
  few centimetres of SDF bias along the normal become decimetres along the ray;
- border: within one stride of the image border (latents only on one side);
- escaped: the ray accumulated less than half its opacity (it went through a hole to `far`);
- front: rendered in front with none of the above (a phantom surface, or the soft union's bias);
- other: behind with none of the above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.ndimage import maximum_filter, minimum_filter

from perception.geff.encoder import FrameTensors, depth_normals, grid_shape, pixel_rays

CAUSES = ("silhouette_front", "silhouette_behind", "grazing", "border", "escaped", "front", "other")


@dataclass(frozen=True)
class RayContext:
    """Per-pixel context of a view at the working resolution: discontinuity (bool), cos of the
    incidence angle, border (bool); all (H, W)."""

    discontinuity: np.ndarray
    cos_incidence: np.ndarray
    border: np.ndarray


def ray_context(ft: FrameTensors, max_latents: int, jump: float = 0.25) -> RayContext:
    """Discontinuity: the depth range over a (2 stride + 1)^2 window exceeds `jump` (m) and 10 % of
    the depth, or the window holds invalid depth. Stride: latent-grid pitch in pixels."""
    depth = ft.depth.cpu().numpy()
    H, W = depth.shape
    gh, gw = grid_shape((H, W), max_latents)
    stride = int(np.ceil(max(H / gh, W / gw)))
    size = 2 * stride + 1
    valid = depth > 0
    hi = maximum_filter(np.where(valid, depth, 0.0), size=size)
    lo = minimum_filter(np.where(valid, depth, np.inf), size=size)
    holes = minimum_filter(valid.astype(np.uint8), size=size) == 0
    disc = ((hi - lo) > np.maximum(jump, 0.1 * depth)) | holes
    n = depth_normals(ft).cpu().numpy()
    rr, cc = np.mgrid[0:H, 0:W]
    d = pixel_rays(ft.K.cpu(), torch.as_tensor(rr.ravel()), torch.as_tensor(cc.ravel())).numpy().reshape(H, W, 3)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    cos = np.abs((n * d).sum(-1))
    cos = np.where(np.linalg.norm(n, axis=-1) > 0.5, cos, 1.0)
    border = (rr < stride) | (rr >= H - stride) | (cc < stride) | (cc >= W - stride)
    return RayContext(disc, cos, border)


def classify(
    pred: np.ndarray,
    ref: np.ndarray,
    acc: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    ctx: RayContext,
    threshold: float = 0.5,
    grazing_cos: float = 0.3,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Cause index into CAUSES per ray (-1 where the error is within threshold), and the boolean
    mask of each cause over all rays (overlapping)."""
    err = pred - ref
    large = np.abs(err) > threshold
    disc = ctx.discontinuity[rows, cols]
    masks = {
        "silhouette_front": disc & (err < 0),
        "silhouette_behind": disc & (err > 0),
        "grazing": ctx.cos_incidence[rows, cols] < grazing_cos,
        "border": ctx.border[rows, cols],
        "escaped": acc < 0.5,
        "front": err < 0,
        "other": np.ones_like(large),
    }
    cause = np.full(len(pred), -1, np.int64)
    for i, name in enumerate(CAUSES):
        cause[large & (cause < 0) & masks[name]] = i
    return cause, {k: v & large for k, v in masks.items()}


def summarise(causes: list[np.ndarray], overlaps: list[dict[str, np.ndarray]], errors: list[np.ndarray]) -> dict:
    """Fractions of all evaluated rays: large, per cause (exclusive and overlapping), and the
    share of the squared error each cause carries."""
    cause = np.concatenate(causes)
    err = np.concatenate(errors)
    n = max(len(cause), 1)
    sq = float(np.sum(err**2)) or 1.0
    out = {
        "rays": int(len(cause)),
        "large_fraction": round(float(np.mean(cause >= 0)), 5),
        "median_abs_error_m": round(float(np.median(np.abs(err))), 4),
        "mean_signed_error_m": round(float(np.mean(err)), 4),
        "mean_signed_error_small_m": round(float(np.mean(err[cause < 0])), 4) if np.any(cause < 0) else 0.0,
        "exclusive": {},
        "overlap": {},
        "squared_error_share": {},
    }
    for i, name in enumerate(CAUSES):
        out["exclusive"][name] = round(float(np.sum(cause == i)) / n, 5)
        out["overlap"][name] = round(float(sum(o[name].sum() for o in overlaps)) / n, 5)
        out["squared_error_share"][name] = round(float(np.sum(err[cause == i] ** 2)) / sq, 4)
    out["squared_error_share"]["small"] = round(float(np.sum(err[cause < 0] ** 2)) / sq, 4)
    return out
