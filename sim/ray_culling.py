"""Which pixels' rays could meet a movable geom: cone-sphere culling over image tiles.

`mj_multiRay` tests every body of the model for every ray, so a ray's cost grows with the
number of bodies, and most of a frame (floor, walls, furniture) meets nothing that moves. The
image is cut into square tiles; each tile's rays lie inside a cone (its axis and half-angle are
fixed in the camera frame). A movable geom can only be hit by rays of tiles whose cone meets the
geom's bounding sphere (MuJoCo's `geom_rbound` about `geom_xpos`). Those rays are cast against
the full model; all others against the static scene (`sim.model_builder.StaticScene`), which
gives the same hit, because nothing else lies along them. The test is conservative (it may flag
a tile whose rays all miss, never the other way), so the image is identical to a full cast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

TILE_PX = 16  # 20 x 15 tiles at 320x240: small enough to cull well, few enough to test fast
_ANGLE_MARGIN = 1e-6  # rad: round-off between the cone test and MuJoCo's own arithmetic


@dataclass(frozen=True)
class TileCones:
    """The cones of an image's tiles, in the camera frame.

    `pixel_tile[i]`: the tile of pixel i (row-major); `axis_cam[t]`: unit axis of tile t;
    `half_angle[t]`: rad, the largest angle between that axis and one of the tile's rays.
    """

    pixel_tile: NDArray[np.intp]
    axis_cam: NDArray[np.float64]
    half_angle: NDArray[np.float64]

    @property
    def count(self) -> int:
        return len(self.half_angle)


def tile_cones(unit_rays_cam: NDArray[np.float64], width: int, height: int, tile_px: int = TILE_PX) -> TileCones:
    """Cones of `tile_px`-square tiles over a `width` x `height` image whose per-pixel unit rays
    (camera frame, row-major, shape (height * width, 3)) are `unit_rays_cam`."""
    if tile_px < 1:
        raise ValueError(f"tile_cones: tile_px must be >= 1, got {tile_px}")
    cols = -(-width // tile_px)
    v, u = np.divmod(np.arange(width * height), width)
    pixel_tile = (v // tile_px) * cols + u // tile_px
    count = int(pixel_tile.max()) + 1
    sums = np.zeros((count, 3))
    np.add.at(sums, pixel_tile, unit_rays_cam)
    axis = sums / np.linalg.norm(sums, axis=1, keepdims=True)
    cos = np.clip(np.einsum("ij,ij->i", unit_rays_cam, axis[pixel_tile]), -1.0, 1.0)
    half = np.zeros(count)
    np.maximum.at(half, pixel_tile, np.arccos(cos))
    return TileCones(pixel_tile=pixel_tile, axis_cam=axis, half_angle=half)


def tiles_meeting_spheres(
    cones: TileCones,
    R_world_cam: NDArray[np.float64],
    origin: NDArray[np.float64],
    centers: NDArray[np.float64],
    radii: NDArray[np.float64],
    cutoff: float,
) -> NDArray[np.bool_]:
    """Which tiles' cones meet at least one sphere (world frame centres, radii m) closer than
    `cutoff` m (a sphere beyond it is skipped by `mj_multiRay` too). A sphere around the origin,
    or with no positive radius (an unbounded geom), meets every tile."""
    meets = np.zeros(cones.count, dtype=bool)
    if len(radii) == 0:
        return meets
    offset = centers - origin
    dist = np.linalg.norm(offset, axis=1)
    near = dist <= cutoff + radii
    offset, dist, radii = offset[near], dist[near], radii[near]
    if np.any((dist <= radii) | (radii <= 0.0)):
        meets[:] = True
        return meets
    if len(dist) == 0:
        return meets
    # einsum rather than `@`: keeps these small products off the threaded BLAS.
    axes = np.einsum("tj,kj->tk", cones.axis_cam, R_world_cam)  # (tiles, 3), world frame
    cos_theta = np.clip(np.einsum("tk,sk->ts", axes, offset / dist[:, None]), -1.0, 1.0)  # (tiles, spheres)
    reach = cones.half_angle[:, None] + np.arcsin(radii / dist)[None, :] + _ANGLE_MARGIN
    return np.any(np.arccos(cos_theta) <= reach, axis=1)
