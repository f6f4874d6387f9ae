"""The ground as flat paint: where camera rays meet the floor plane and its labelled regions.

Every downward ray of a frame tests the floor plane and each ground-region box in
`mj_multiRay`, which is about a fifth of a cast. The ground is flat, so the hit is closed form:
the ray meets the plane z = 0, and a region (floor, lawn, road, carpet, ...) where that point
lies inside the region's rectangle, at the height of the region's top (later regions lie higher,
so the region painted last wins, as in the model). The regions' 1 mm side faces are not cast:
a ray grazing a region's edge may see the region's top where MuJoCo would report its side, a
difference of millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class GroundPlan:
    """The ground of a world. Ids are geom ids of the full model (`plane_geom` -1: none);
    `region_rect` rows are (x_min, y_min, x_max, y_max) m, `region_top` m, in paint order."""

    plane_geom: int
    region_geoms: NDArray[np.int32]
    region_rect: NDArray[np.float64]
    region_top: NDArray[np.float64]

    @classmethod
    def from_model(cls, m: mujoco.MjModel, ground: list[int], to_full: NDArray[np.int32]) -> "GroundPlan":
        """Read the plane and the axis-aligned region boxes `ground` (ids in `m`) off a compiled
        model; `to_full` maps `m`'s geom ids to the full model's."""
        plane, regions = -1, []
        for g in ground:
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                if m.geom_pos[g][2] != 0.0 or not np.array_equal(m.geom_quat[g], [1.0, 0.0, 0.0, 0.0]):
                    raise ValueError("GroundPlan: the ground plane must be z = 0, facing up")
                plane = int(to_full[g])
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                if not np.array_equal(m.geom_quat[g], [1.0, 0.0, 0.0, 0.0]):
                    raise ValueError(f"GroundPlan: region geom {g} is not axis-aligned")
                (x, y, z), (sx, sy, sz) = m.geom_pos[g], m.geom_size[g]
                regions.append((int(to_full[g]), (x - sx, y - sy, x + sx, y + sy), z + sz))
            else:
                raise ValueError(f"GroundPlan: ground geom {g} is neither a plane nor a box")
        regions.sort(key=lambda r: r[2])  # the highest is painted last
        return cls(
            plane_geom=plane,
            region_geoms=np.array([r[0] for r in regions], dtype=np.int32),
            region_rect=np.array([r[1] for r in regions], dtype=np.float64).reshape(-1, 4),
            region_top=np.array([r[2] for r in regions], dtype=np.float64),
        )

    def hit(
        self, origin: NDArray[np.float64], dirs: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        """(distance along each ray m, inf where it misses the ground; full-model geom id, -1)
        for rays from `origin` along unit `dirs` (n, 3), world frame."""
        ox, oy, oz = (float(c) for c in origin)
        # Horizontal rays give inf and nan along the way; they fail every comparison below.
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.divide(-1.0, dirs[:, 2])
            t0 = oz * inv  # to the plane z = 0
            x = t0 * dirs[:, 0]
            x += ox
            y = t0 * dirs[:, 1]
            y += oy
            geom = np.full(len(inv), self.plane_geom, dtype=np.int32)
            top = np.zeros(len(inv))
            inside = np.empty(len(inv), dtype=bool)
            scratch = np.empty(len(inv), dtype=bool)
            for gid, (x0, y0, x1, y1), z in zip(self.region_geoms, self.region_rect, self.region_top):
                np.greater_equal(x, x0, out=inside)
                inside &= np.less_equal(x, x1, out=scratch)
                inside &= np.greater_equal(y, y0, out=scratch)
                inside &= np.less_equal(y, y1, out=scratch)
                np.copyto(geom, gid, where=inside)
                np.copyto(top, z, where=inside)
            t = np.subtract(oz, top, out=top)
            t *= inv
            missed = ~(inv > 0.0) | ~(t >= 0.0) | (geom < 0)  # inv > 0: the ray points down
        t[missed] = np.inf
        geom[missed] = -1
        return t, geom
