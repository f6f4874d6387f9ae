"""The 2D semantic grid (paper: "GeFF for Navigation"): map points projected onto `map` xy.

Per cell: known (any point), occupancy (points between floor + clearance and robot height),
the mean of its points' unit features, and a traversal cost: occupied cells inflated by the
robot radius are lethal; affordance texts ("lawn": 5, "person": inf) add their cost where the
cell's features answer the text, lethal ones inflated further.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.sparse
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from perception.config import GridConfig
from perception.pointmap import PointMap
from perception.scoring import cosine_similarity, softmax_relevance
from perception.types import SemanticGrid

_CHUNK = 32768


@dataclass(frozen=True)
class GridLayers:
    """What the grid knows before affordances: geometry and per-cell mean features."""

    origin_x: float
    origin_y: float
    resolution: float
    occupancy: NDArray[np.bool_]
    known: NDArray[np.bool_]
    features: NDArray[np.float32]
    stamp: float
    ground_cells: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    ground_features: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    """Flat indices (i * W + j) of cells holding floor-level points (z <= floor + clearance) and
    the mean unit feature of those points alone: what the ground there is, without the
    furniture, people or walls standing on it (`region_scores`)."""


def grid_layers(pm: PointMap, config: GridConfig) -> GridLayers:
    """Bin the point map into cells (bounds snap to multiples of the resolution, so cells keep
    their place as the map grows)."""
    res = config.resolution
    near = _near_rows(pm, config.max_point_size)  # rows of the points the grid uses (None: all)
    full = pm
    if near is not None:
        pm = PointMap(pm.points[near], pm.features[:0], pm.resolution[near], pm.version, pm.stamp, pm.unit_features)
    if len(pm) == 0:
        empty = np.zeros((1, 1), bool)
        return GridLayers(0.0, 0.0, res, empty, empty.copy(), np.zeros((1, 1, pm.dim), np.float32), pm.stamp)
    xy = np.asarray(pm.points[:, :2], dtype=np.float64)
    lo = np.floor((xy.min(axis=0) - config.padding) / res) * res
    hi = np.ceil((xy.max(axis=0) + config.padding) / res) * res
    W = max(int(round((hi[0] - lo[0]) / res)), 1)
    H = max(int(round((hi[1] - lo[1]) / res)), 1)
    j = np.clip(((xy[:, 0] - lo[0]) / res).astype(np.int64), 0, W - 1)
    i = np.clip(((xy[:, 1] - lo[1]) / res).astype(np.int64), 0, H - 1)
    cell = i * W + j

    z = np.asarray(pm.points[:, 2], dtype=np.float64)
    obstacle = (z > config.floor_z + config.clearance) & (z < config.floor_z + config.robot_height)
    n_all = np.bincount(cell, minlength=H * W)
    n_obstacle = np.bincount(cell[obstacle], minlength=H * W)

    # Mean of unit point features per cell: sparse (cells x points) @ features, in blocks. The
    # matrix has a row only for each cell the block's points fall in (a product over every
    # cell of a large map allocated and added a dense cells x D array per block); each of
    # those rows is summed exactly as before, so the means are bit for bit the same.
    sums = np.zeros((H * W, pm.dim), np.float32)
    low = z <= config.floor_z + config.clearance
    n_low = np.bincount(cell[low], minlength=H * W)
    ground_cells = np.flatnonzero(n_low)
    ground_sums = np.zeros((len(ground_cells), pm.dim), np.float32)
    for start in range(0, len(pm), _CHUNK):
        block, col = _feature_block(full, near, start, min(start + _CHUNK, len(pm)))
        cells, row = np.unique(cell[start : start + _CHUNK], return_inverse=True)
        S = scipy.sparse.csr_matrix((np.ones(len(row), np.float32), (row, col)), shape=(len(cells), len(block)))
        sums[cells] += S @ block
        on_floor = np.flatnonzero(low[start : start + _CHUNK])
        if len(on_floor):
            g_cells, g_row = np.unique(cell[start : start + _CHUNK][on_floor], return_inverse=True)
            G = scipy.sparse.csr_matrix(
                (np.ones(len(g_row), np.float32), (g_row, col[on_floor])), shape=(len(g_cells), len(block))
            )
            ground_sums[np.searchsorted(ground_cells, g_cells)] += G @ block
    features = sums  # the means in place: a large map's grid is tens of MB
    features /= np.maximum(n_all, 1)[:, None].astype(np.float32)
    ground_features = ground_sums / n_low[ground_cells][:, None].astype(np.float32)
    return GridLayers(
        float(lo[0]),
        float(lo[1]),
        res,
        (n_obstacle >= config.min_points).reshape(H, W),
        (n_all > 0).reshape(H, W),
        features.reshape(H, W, pm.dim),
        pm.stamp,
        ground_cells,
        ground_features,
    )


def _near_rows(pm: PointMap, max_size: float) -> NDArray[np.int64] | None:
    """The rows of voxels no coarser than `max_size` m (None: every row): the projection's far
    level (depth beyond its mapping range, noisy and sparse) is for locating things, not for
    the floor plan."""
    coarse = np.asarray(pm.resolution) > max_size
    if not coarse.any():
        return None
    return np.flatnonzero(~coarse)


def _feature_block(
    pm: PointMap, near: NDArray[np.int64] | None, start: int, end: int
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Unit features for the grid's points [start, end) (indices among the `near` rows) as
    (block, col): point k's feature is block[col[k - start]], col increasing.

    Unit float32 features are read in place: the block is the map's own rows from the first of
    these points to the last (the coarse rows between them are simply never referenced), so a
    large map's features are not copied (a sparse product then reads the same values in the
    same order: the sums are bit for bit those of a gathered copy). Otherwise they are gathered
    and normalised."""
    rows = np.arange(start, end) if near is None else near[start:end]
    features = pm.features
    if pm.unit_features and features.dtype == np.float32:
        first = int(rows[0])
        return features[first : int(rows[-1]) + 1], rows - first
    block = np.asarray(features[rows], dtype=np.float32)
    if not pm.unit_features:
        block = block / np.maximum(np.sqrt(np.einsum("ij,ij->i", block, block)), 1e-12)[:, None]
    return block, np.arange(len(rows))


def inflate(mask: NDArray[np.bool_], radius: float, resolution: float) -> NDArray[np.bool_]:
    """Cells within `radius` (m, centre to centre) of any True cell."""
    if radius <= 0 or not mask.any():
        return mask.copy()
    return distance_transform_edt(~mask) * resolution <= radius + 1e-9


def region_scores(
    layers: GridLayers,
    text: NDArray[np.float32],
    negatives: NDArray[np.float32],
    temperature: float,
    threshold: float,
    min_seed_cells: int = 10,
) -> NDArray[np.float64]:
    """(H*W,) how much each cell's ground is the region `text` (unit (D,) embedding) names,
    against `negatives` ((K, D) unit rows): the larger of two relevances on the cells' floor-level
    features (0 where a cell has none).

    1. The text itself, on the ground's own features (furniture standing on a carpet does not
       hide it).
    2. The region's own look: the cells the text finds (>= `threshold`, at least
       `min_seed_cells` of them) give a prototype, the mean of their features, and every ground
       cell is scored with that prototype in the text's place. The prototype is what the teacher
       says the region is, so a synonym ("rug" for a carpet), noise and the blur at its edges,
       which leave part of a region under the threshold for the text, do not for its own look.
       A prototype that does not itself answer the text is not used (seeds that are noise), and
       the look is scored against the look of the ground clearly not the region (by its name, under
       half the threshold) as well as the negatives.
    """
    H, W = layers.occupancy.shape
    out = np.zeros(H * W)
    feats = layers.ground_features
    if len(layers.ground_cells) == 0:
        return out
    by_text = softmax_relevance(
        cosine_similarity(feats, np.vstack([text, negatives]).astype(np.float32)), 1, temperature
    )
    out[layers.ground_cells] = by_text
    seeds = by_text >= threshold
    if int(seeds.sum()) < min_seed_cells:
        return out
    proto = feats[seeds].mean(axis=0)
    proto = (proto / max(float(np.linalg.norm(proto)), 1e-12)).astype(np.float32)
    rows = np.vstack([text, negatives]).astype(np.float32)
    if softmax_relevance(cosine_similarity(proto[None], rows, unit=True), 1, temperature)[0] < threshold:
        return out
    # Against the look of the rest of the ground too: without it, ground that is merely ground
    # (a road beside a lawn) can be nearer the region's prototype than any generic negative,
    # and the whole floor would be the region.
    other = by_text < threshold / 2  # clearly not the region by its name
    rest = feats[other].mean(axis=0) if int(other.sum()) >= min_seed_cells else None
    contrast = negatives if rest is None else np.vstack([rest / max(float(np.linalg.norm(rest)), 1e-12), negatives])
    by_look = softmax_relevance(
        cosine_similarity(feats, np.vstack([proto, contrast]).astype(np.float32)), 1, temperature
    )
    out[layers.ground_cells] = np.maximum(by_text, by_look)
    return out


def semantic_grid(
    layers: GridLayers,
    affordance_scores: Mapping[str, NDArray[np.float64]],
    affordance_costs: Mapping[str, float],
    config: GridConfig,
) -> SemanticGrid:
    """Combine geometry and affordances into the cost layer.

    `affordance_scores[text]` is the per-cell relevance (H*W,) of that text; a cell "is" the text
    where the score reaches `config.affordance_threshold` and it is known. Finite costs add
    (scaled by the score); infinite ones are lethal and inflated by `lethal_inflation`.
    """
    H, W = layers.occupancy.shape
    cost = np.zeros((H, W), np.float32)
    lethal = inflate(layers.occupancy, config.robot_radius, layers.resolution)
    for text, value in affordance_costs.items():
        score = affordance_scores[text].reshape(H, W)
        hit = (score >= config.affordance_threshold) & layers.known
        if math.isinf(value) and value > 0:
            lethal |= inflate(hit, config.robot_radius + config.lethal_inflation, layers.resolution)
        else:
            near = inflate(hit, config.region_margin, layers.resolution) & layers.known
            share = np.maximum(score, config.affordance_threshold).astype(np.float32)
            cost += np.where(near, np.float32(value) * share, np.float32(0))
    cost[lethal] = np.inf
    return SemanticGrid(
        origin_x=layers.origin_x,
        origin_y=layers.origin_y,
        resolution=layers.resolution,
        occupancy=layers.occupancy,
        known=layers.known,
        features=layers.features,
        cost=cost,
        stamp=layers.stamp,
    )
