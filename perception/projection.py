"""The projection backend (the paper's baseline): teacher features back-projected onto depth.

Every valid depth pixel becomes a point in `map`; points fall into voxels (finer for wrist
frames) that keep a running mean of position and feature, an observation weight and an
occupancy evidence. Before a frame's hits are added, voxels the frame sees through are carved
(evidence decreases; at zero the voxel is removed), so things that moved or left disappear.
Memory is bounded: past `max_voxels` the least recently seen voxels are evicted.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from numpy.typing import NDArray
from scipy.ndimage import minimum_filter

from drivers.camera import CameraIntrinsics, RGBDFrame
from perception.config import ProjectionConfig
from perception.pointmap import PointMap
from perception.teachers import TeacherFeatures
from perception.types import PerceptionError

_BITS = 20
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


FAR_LEVEL = 2
"""Voxel key level of the far, coarse head-camera points (0 head, 1 wrist)."""


def pack_keys(index: NDArray[np.int64], level: int) -> NDArray[np.int64]:
    """(N, 3) integer voxel coordinates (|c| < 2**19) and a level (0..3) -> (N,) int64 keys."""
    c = index + _OFFSET
    return (np.int64(level) << (3 * _BITS)) | (c[:, 0] << (2 * _BITS)) | (c[:, 1] << _BITS) | c[:, 2]


def unpack_keys(keys: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Inverse of `pack_keys`: ((N, 3) coordinates, (N,) levels)."""
    k = np.asarray(keys, dtype=np.int64)
    coords = np.stack([(k >> (2 * _BITS)) & _MASK, (k >> _BITS) & _MASK, k & _MASK], axis=1) - _OFFSET
    return coords, k >> (3 * _BITS)


def _unit_rows(a: NDArray[np.float32]) -> NDArray[np.float32]:
    """Rows scaled to unit length in place (zero rows stay zero)."""
    norms = np.sqrt(np.einsum("ij,ij->i", a, a))
    a /= np.maximum(norms, 1e-12)[:, None]
    return a


class VoxelStore:
    """A sparse voxel map in contiguous arrays (alive voxels are rows [0, n)).

    Written here rather than taken from a library because it needs, together and vectorised,
    a hash from voxel to row, running means of position and a D-dimensional feature, occupancy
    evidence for carving, recency-based eviction, and zero-copy snapshots for queries. Features
    are kept as unit vectors (the direction of the running mean: all a cosine needs), so queries
    skip the per-point norms. The index
    is a sorted key array searched with `np.searchsorted`; removal swaps the last rows into the
    holes so the arrays stay dense.
    """

    def __init__(
        self,
        dim: int,
        max_voxels: int,
        feature_dtype: str = "float16",
        max_weight: float = 400.0,
        evidence_cap: float = 3.0,
        min_update: float = 0.0,
    ) -> None:
        self.dim = int(dim)
        self.min_update = float(min_update)
        self.max_voxels = int(max_voxels)
        self.feature_dtype = np.dtype(feature_dtype)
        self.max_weight = float(max_weight)
        self.evidence_cap = float(evidence_cap)
        self.version = 0
        self._allocate(self.max_voxels)

    # -- storage -------------------------------------------------------------------------------
    def _allocate(self, capacity: int) -> None:
        # Full capacity up front, uninitialised: the OS maps pages only when rows are first
        # written, so memory grows with the map and no growth step ever copies it.
        self.n = 0
        self.key = np.empty(capacity, np.int64)
        self.pos = np.empty((capacity, 3), np.float32)
        self.feat = np.empty((capacity, self.dim), self.feature_dtype)
        self.weight = np.empty(capacity, np.float32)
        self.evidence = np.empty(capacity, np.float32)
        self.size = np.empty(capacity, np.float32)
        self.last_seen = np.empty(capacity, np.float64)
        # The version at which each row's content last changed: queries recompute only rows
        # newer than the version they last saw (perception.service's relevance cache).
        self.changed = np.empty(capacity, np.int64)
        self._sorted_keys = np.zeros(0, np.int64)
        self._sorted_rows = np.zeros(0, np.int64)

    def _arrays(self) -> list[str]:
        return ["key", "pos", "feat", "weight", "evidence", "size", "last_seen", "changed"]

    def memory_bytes(self) -> int:
        """Bytes of the rows in use plus the index (what the map holds, not the reservation)."""
        row = sum(getattr(self, a)[:1].nbytes for a in self._arrays())
        return int(self.n * row + self._sorted_keys.nbytes + self._sorted_rows.nbytes)

    def reset(self) -> None:
        self._allocate(self.max_voxels)
        self.version += 1

    # -- index ---------------------------------------------------------------------------------
    def lookup(self, keys: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Rows of `keys` and whether each exists (rows of missing keys are meaningless)."""
        if len(self._sorted_keys) == 0:
            return np.zeros(len(keys), np.int64), np.zeros(len(keys), bool)
        at = np.searchsorted(self._sorted_keys, keys)
        at = np.minimum(at, len(self._sorted_keys) - 1)
        found = self._sorted_keys[at] == keys
        return self._sorted_rows[at], found

    def known_first(self, keys: NDArray[np.int64]) -> tuple[NDArray[np.int64], int]:
        """An order of `keys` for `add`: those already mapped first, by their row (so the
        update's gathers and scatters walk the arrays forward), then the new ones in their
        given order; and how many are mapped. `add` takes keys in any order and gives the same
        map; in this one it reads the mapped keys' observations as views instead of copies."""
        rows, found = self.lookup(keys)
        known = np.nonzero(found)[0]
        known = known[np.argsort(rows[known], kind="stable")]
        return np.concatenate([known, np.nonzero(~found)[0]]), len(known)

    def _index_insert(self, keys: NDArray[np.int64], rows: NDArray[np.int64]) -> None:
        order = np.argsort(keys)
        keys, rows = keys[order], rows[order]
        at = np.searchsorted(self._sorted_keys, keys)
        self._sorted_keys = np.insert(self._sorted_keys, at, keys)
        self._sorted_rows = np.insert(self._sorted_rows, at, rows)

    def remove(self, rows: NDArray[np.int64]) -> int:
        """Delete voxels at `rows`; returns how many. Keeps rows [0, n) dense."""
        rows = np.unique(np.asarray(rows, dtype=np.int64))
        if len(rows) == 0:
            return 0
        n, k = self.n, len(rows)
        keep_n = n - k
        doomed = np.zeros(n, bool)
        doomed[rows] = True
        holes = rows[rows < keep_n]
        movers = np.nonzero(~doomed[keep_n:n])[0] + keep_n
        # Drop removed keys from the index, then repoint the movers' keys to their holes.
        at = np.searchsorted(self._sorted_keys, self.key[rows])
        self._sorted_keys = np.delete(self._sorted_keys, at)
        self._sorted_rows = np.delete(self._sorted_rows, at)
        if len(movers):
            for name in self._arrays():
                arr = getattr(self, name)
                arr[holes] = arr[movers]
            at = np.searchsorted(self._sorted_keys, self.key[holes])
            self._sorted_rows[at] = holes
        self.n = keep_n
        self.version += 1
        self.changed[holes] = self.version  # another voxel lives there now
        return k

    # -- updates -------------------------------------------------------------------------------
    def add(
        self,
        keys: NDArray[np.int64],
        positions: NDArray[np.float64],
        features: NDArray[np.float32],
        weight: NDArray[np.floating],
        voxel_size: float,
        stamp: float,
    ) -> None:
        """One frame's observations, one row per distinct voxel key (keys unique).

        `weight` is each observation's weight: the number of pixels that fell into the voxel, so
        a close view (many pixels per voxel, sharper teacher patches relative to the object)
        counts more than a distant one. Existing voxels: weighted running mean of position and
        feature, total weight capped at `max_weight` (so a changed scene overwrites old
        features), and every observation moves the mean at least `min_update` of the way (so
        what the map shows follows the latest views: a person's features fade from the floor
        they stood on); evidence + 1 (capped).
        New voxels: appended; past `max_voxels` the least recently seen are evicted first.
        `features` may be overwritten. Keys in the order `known_first` gives are read faster.
        """
        rows, found = self.lookup(keys)
        n_known = int(np.count_nonzero(found))
        # Mapped keys first (`known_first`): their observations are slices (views), not copies.
        known: "slice | NDArray[np.bool_]" = found
        new: "slice | NDArray[np.bool_]" = ~found
        if found[:n_known].all():
            known, new = slice(0, n_known), slice(n_known, len(keys))
        old = rows[known]
        if len(old):
            w = self.weight[old]
            w_new = weight[known]
            a = np.maximum(w_new / (w + w_new), self.min_update)[:, None]
            self.pos[old] += (positions[known].astype(np.float32) - self.pos[old]) * a
            # f_old * (1 - a) + f_new * a, in place on the gathered copy and the observations.
            f = self.feat[old].astype(np.float32, copy=False)
            f *= 1.0 - a
            f_new = features[known]
            f_new *= a
            f += f_new
            self.feat[old] = _unit_rows(f)
            self.weight[old] = np.minimum(w + w_new, self.max_weight)
            self.evidence[old] = np.minimum(self.evidence[old] + 1.0, self.evidence_cap)
            self.last_seen[old] = stamp
            self.changed[old] = self.version + 1

        new_keys = keys[new]
        if len(new_keys) == 0:
            self.version += 1
            return
        new_pos, new_feat, new_w = positions[new], features[new], weight[new]
        if len(new_keys) > self.max_voxels:
            keep = np.sort(np.argsort(-new_w, kind="stable")[: self.max_voxels])
            new_keys, new_pos, new_feat, new_w = new_keys[keep], new_pos[keep], new_feat[keep], new_w[keep]
        overflow = self.n + len(new_keys) - self.max_voxels
        if overflow > 0:
            oldest = np.argpartition(self.last_seen[: self.n], overflow - 1)[:overflow]
            self.remove(oldest)
        start, end = self.n, self.n + len(new_keys)
        self.key[start:end] = new_keys
        self.pos[start:end] = new_pos
        self.feat[start:end] = _unit_rows(np.asarray(new_feat, dtype=np.float32))
        self.weight[start:end] = np.minimum(new_w, self.max_weight)
        self.evidence[start:end] = 1.0
        self.size[start:end] = voxel_size
        self.last_seen[start:end] = stamp
        self.n = end
        self._index_insert(new_keys, np.arange(start, end, dtype=np.int64))
        self.version += 1
        self.changed[start:end] = self.version

    def carve(
        self,
        T_world_cam: NDArray[np.float64],
        intrinsics: CameraIntrinsics,
        depth_floor: NDArray[np.float32],
        min_depth: float,
        max_depth: float,
        margin: float,
        miss: float,
    ) -> int:
        """Lower the evidence of voxels this view sees through; remove those at zero.

        `depth_floor` is H x W depth, 0 where invalid, already min-filtered: a voxel is seen
        through only if every pixel around its projection measured farther than the voxel plus
        max(margin, 2 voxel sizes). Returns the number of voxels removed.
        """
        n = self.n
        if n == 0:
            return 0
        R = T_world_cam[:3, :3].astype(np.float32)
        t = T_world_cam[:3, 3].astype(np.float32)
        pc = (self.pos[:n] - t) @ R  # rows are R^T (p - t): camera optical coordinates
        z = pc[:, 2]
        ahead = np.nonzero(z > max(min_depth, 1e-3))[0]
        if len(ahead) == 0:
            return 0
        za = z[ahead]
        fx, fy, cx, cy = (float(x) for x in (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy))
        u = np.rint(fx * pc[ahead, 0] / za + cx).astype(np.int64)
        v = np.rint(fy * pc[ahead, 1] / za + cy).astype(np.int64)
        H, W = depth_floor.shape
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        rows, za, u, v = ahead[inside], za[inside], u[inside], v[inside]
        d = depth_floor[v, u]
        free = (d > za + np.maximum(margin, 2.0 * self.size[rows])) & (d < max_depth)
        seen_through = rows[free]
        if len(seen_through) == 0:
            return 0
        self.evidence[seen_through] -= miss
        self.version += 1
        return self.remove(seen_through[self.evidence[seen_through] <= 0])


class ProjectionBackend:
    """Projection of teacher features onto depth points, voxelised (see module docstring)."""

    name = "projection"

    def __init__(self, dim: int, config: ProjectionConfig | None = None) -> None:
        self.config = config or ProjectionConfig()
        c = self.config
        self.store = VoxelStore(dim, c.max_voxels, c.feature_dtype, c.max_weight, c.evidence_cap, c.min_update)
        self._rays: dict[CameraIntrinsics, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self.frames = 0
        self.stamp = 0.0

    def _ray_grid(self, K: CameraIntrinsics) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        grid = self._rays.get(K)
        if grid is None:
            # float64 from plain floats: the same intrinsics must give the same rays whether
            # they arrive as numpy or Python scalars (e.g. after a trip over the wire).
            u = (np.arange(K.width, dtype=np.float64) - float(K.cx)) / float(K.fx)
            v = (np.arange(K.height, dtype=np.float64) - float(K.cy)) / float(K.fy)
            grid = (np.broadcast_to(u[None, :], (K.height, K.width)), np.broadcast_to(v[:, None], (K.height, K.width)))
            self._rays[K] = grid
        return grid

    def voxel_size_for(self, camera: str) -> tuple[float, int]:
        if camera in self.config.wrist_cameras:
            return self.config.wrist_voxel_size, 1
        return self.config.voxel_size, 0

    def integrate(self, frame: RGBDFrame, teacher: TeacherFeatures) -> None:
        c = self.config
        K = frame.intrinsics
        depth = frame.depth
        if teacher.image_shape != depth.shape:
            raise PerceptionError(
                f"frame {frame.frame_id}: teacher features are for an image of {teacher.image_shape}, "
                f"the depth is {depth.shape}"
            )
        voxel_size, level = self.voxel_size_for(frame.camera)
        max_depth = c.wrist_max_depth if level == 1 else c.max_depth
        with np.errstate(invalid="ignore"):
            measured = np.isfinite(depth) & (depth > c.min_depth)
            valid = measured & (depth < max_depth)
        if c.carve:
            # Any measurement, even beyond the mapping range, shows the space before it is free.
            floor = np.where(measured & (depth < c.carve_max_depth), depth, np.float32(0)).astype(np.float32)
            if c.carve_window > 1:
                floor = minimum_filter(floor, size=c.carve_window, mode="nearest")
            self.store.carve(frame.T_world_cam, K, floor, c.min_depth, c.carve_max_depth, c.carve_margin, c.miss)

        added = self._add_pixels(frame, teacher, valid, voxel_size, level)
        if level == 0 and c.far_depth > max_depth:
            # The far level: what lies beyond the mapping range in coarse voxels, so a
            # receptacle in plain view is located before the robot is within `max_depth` of it
            # (docs/perception.md, "Far level"). The grid leaves these points out.
            with np.errstate(invalid="ignore"):
                far = measured & (depth >= max_depth) & (depth < c.far_depth)
            added = self._add_pixels(frame, teacher, far, c.far_voxel_size, FAR_LEVEL) or added
        if added:
            self.frames += 1
            self.stamp = max(self.stamp, frame.stamp)

    def _add_pixels(
        self, frame: RGBDFrame, teacher: TeacherFeatures, valid: NDArray[np.bool_], voxel_size: float, level: int
    ) -> bool:
        """Back-project the `valid` pixels into `level` voxels of `voxel_size` m; False if none."""
        depth, K = frame.depth, frame.intrinsics
        rows, cols = np.nonzero(valid)
        if len(rows) == 0:
            return False
        d = depth[rows, cols].astype(np.float64)
        xr, yr = self._ray_grid(K)
        pc = np.stack([xr[rows, cols] * d, yr[rows, cols] * d, d], axis=1)
        T = frame.T_world_cam
        pw = pc @ T[:3, :3].T + T[:3, 3]

        index = np.floor(pw / voxel_size).astype(np.int64)
        in_range = np.all(np.abs(index) < _OFFSET, axis=1)
        if not np.all(in_range):
            index, pw, rows, cols = index[in_range], pw[in_range], rows[in_range], cols[in_range]
        keys = pack_keys(index, level)
        ukeys, inverse = np.unique(keys, return_inverse=True)
        m = len(ukeys)
        n_px = np.bincount(inverse, minlength=m).astype(np.float64)
        pos = np.stack([np.bincount(inverse, weights=pw[:, k], minlength=m) for k in range(3)], axis=1)
        pos /= n_px[:, None]
        # The store's preferred order (mapped voxels first, by row): the voxels' features are
        # then made in that order and the update reads them in place. Same map in any order.
        order, _ = self.store.known_first(ukeys)
        rank = np.empty(m, np.int64)
        rank[order] = np.arange(m)
        ukeys, n_px, pos = ukeys[order], n_px[order], pos[order]

        # Per-voxel mean teacher feature without materialising per-pixel features: count
        # (voxel, patch) pairs, then one sparse (voxels x patches) @ (patches x D) product.
        patches = teacher.patch_index(rows, cols)
        n_patches = teacher.grid_shape[0] * teacher.grid_shape[1]
        pairs, counts = np.unique(inverse * n_patches + patches, return_counts=True)
        voxel = rank[pairs // n_patches]
        weights = scipy.sparse.csr_matrix(
            (counts.astype(np.float32) / n_px[voxel].astype(np.float32), (voxel, pairs % n_patches)),
            shape=(m, n_patches),
        )
        feats = np.asarray(weights @ teacher.flat(), dtype=np.float32)
        self.store.add(ukeys, pos, feats, n_px, voxel_size, frame.stamp)
        return True

    def point_map(self) -> PointMap:
        s = self.store
        n = s.n
        return PointMap(
            s.pos[:n],
            s.feat[:n],
            s.size[:n],
            s.version,
            self.stamp,
            unit_features=True,
            changed=s.changed[:n],
            last_seen=s.last_seen[:n],
        )

    def forget(self, rows: NDArray[np.int64]) -> None:
        """Drop these rows of the current point map (`perception.pointmap.ForgettingBackend`)."""
        self.store.remove(rows)

    def reset(self) -> None:
        self.store.reset()
        self.frames = 0
        self.stamp = 0.0

    def memory_bytes(self) -> int:
        return self.store.memory_bytes()
