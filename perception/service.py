"""The perception service: one implementation of `PerceptionService` over any map backend.

`MapPerceptionService` owns a text encoder, a teacher and a `MapBackend` (projection voxels or
the GeFF field decoded to points). Queries, clustering, the grid and distances run on the
backend's `PointMap`, with per-version caches (KD-tree, grid layers, text embeddings). Every call
validates its input and raises `PerceptionError` naming what was wrong; the map is untouched by
a rejected call. `make_perception(config)` picks the backend, or a Zenoh client.
"""

from __future__ import annotations

import math
import threading
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from drivers.camera import RGBDFrame
from perception.clustering import cluster_points, prefetch
from perception.config import PerceptionConfig, parse_config
from perception.encoders import make_teacher, make_text_encoder
from perception.grid import GridLayers, grid_layers, region_scores, semantic_grid
from perception.lexicon import synonyms
from perception.pointmap import ForgettingBackend, MapBackend, PointMap
from perception.scoring import RelevanceCache, cosine_similarity, merge_prompts, softmax_relevance
from perception.teachers import Teacher
from perception.text import TextEncoder
from perception.types import Cluster, PerceptionError, PerceptionService, QueryResult, SemanticGrid
from perception.validation import (
    MAX_TEXT_CHARS,
    MAX_TEXTS,
    check_cluster,
    check_frame,
    check_points,
    check_positive,
    check_texts,
)

TRANSIENT_FRINGE = 0.25
"""m, horizontally: how near a forgotten transient row (a person's) an aged row above the floor
must be to be forgotten with it (half a person's width: their outline, whatever it scores)."""


class MapPerceptionService:
    """`PerceptionService` over a `MapBackend`; thread-safe (one lock around every call)."""

    def __init__(
        self,
        backend: MapBackend,
        text: TextEncoder,
        teacher: Teacher,
        config: PerceptionConfig | dict | None = None,
    ) -> None:
        self.config = parse_config(config)
        if teacher.dim != text.dim:
            raise PerceptionError(
                f"perception: teacher {teacher.name} makes {teacher.dim}-d features but text encoder "
                f"{text.name} embeds into {text.dim}-d"
            )
        self.backend = backend
        self.text = text
        self.teacher = teacher
        self._lock = threading.RLock()
        self._frame_ids: set[str] = set()
        self._tree: tuple[int, cKDTree | None] | None = None
        self._layers: tuple[int, GridLayers] | None = None
        self._grid: tuple[tuple, SemanticGrid] | None = None  # last answer, per (version, affordances)
        # query/locate scores, per text set: a search keeps the object, the receptacle, hints,
        # "person" (turns) and a few synonyms live at once
        self._relevance_cache = RelevanceCache(size=12)
        self._transient_checked = -math.inf  # rows last seen before this stamp were checked
        prefetch()  # scikit-learn's import, off the start-up's critical path

    # -- mapping ---------------------------------------------------------------------------------
    def integrate(self, frame: RGBDFrame) -> None:
        with self._lock:
            check_frame(frame, self.config.cameras)
            if frame.frame_id in self._frame_ids:
                raise PerceptionError(f"frame {frame.frame_id}: already integrated (frame ids must be unique)")
            features = self.teacher.features(frame)
            self.backend.integrate(frame, features)
            self._frame_ids.add(frame.frame_id)
            self._forget_transient(float(frame.stamp))

    def _forget_transient(self, now: float) -> None:
        """Forget the map rows that answer a `grid.transient` text (people) and that no view has
        seen for `grid.transient_memory` s before `now` (s). Each row is judged once, when it
        passes that age (a row seen again is judged again later), so a frame scores the few
        rows that just aged, not the map.

        Why: carving removes what a view sees through, but a person who walked on leaves voxels
        no later view sees through: seen against an open doorway (no depth returns past it),
        or from where the robot no longer looks. People are lethal and inflated, so in the lab
        such a trail closed the way to the workbench for the rest of the trial. A person who
        stands still out of view is forgotten too, and mapped again when seen."""
        g = self.config.grid
        cutoff = now - g.transient_memory
        backend = self.backend
        if not g.transient or not isinstance(backend, ForgettingBackend) or cutoff <= self._transient_checked:
            return
        pm = backend.point_map()
        if pm.last_seen is None:
            return
        rows = np.flatnonzero((pm.last_seen < cutoff) & (pm.last_seen >= self._transient_checked))
        self._transient_checked = cutoff
        if len(rows) == 0:
            return
        pos, neg = merge_prompts(list(g.transient), list(self.config.query.negatives))
        scores = self._relevance(pm.features[rows], pos, neg, unit=pm.unit_features)
        doomed = rows[scores >= g.affordance_threshold]
        if len(doomed) == 0:
            return
        # The person's outline: voxels whose features blend them with what is behind them (a
        # side seen edge-on) score too low to be "person" but are their body all the same.
        # Aged rows above the floor within `TRANSIENT_FRINGE` (horizontally) of a forgotten one
        # go with it; a table beside them, unseen as long, loses its near edge until seen again.
        points = np.asarray(pm.points, dtype=np.float64)
        aged = np.flatnonzero((pm.last_seen < cutoff) & (points[:, 2] > g.floor_z + g.clearance))
        distance, _ = cKDTree(points[doomed, :2]).query(points[aged, :2], distance_upper_bound=TRANSIENT_FRINGE)
        backend.forget(np.union1d(doomed, aged[np.isfinite(distance)]))

    def reset(self) -> None:
        with self._lock:
            self.backend.reset()
            self._frame_ids.clear()
            self._tree = None
            self._layers = None
            self._grid = None
            self._relevance_cache.clear()
            self._transient_checked = -math.inf

    def point_map(self) -> PointMap:
        """The backend's current point map (views; valid until the next integrate)."""
        with self._lock:
            return self.backend.point_map()

    @property
    def frames_integrated(self) -> int:
        return len(self._frame_ids)

    # -- language --------------------------------------------------------------------------------
    def _prompts(
        self, positives: Sequence[str], negatives: Sequence[str] | None, what: str
    ) -> tuple[list[str], list[str]]:
        pos = check_texts(positives, f"{what}: positives")
        neg = (
            self.config.query.negatives
            if negatives is None
            else check_texts(negatives, f"{what}: negatives", allow_empty=True)
        )
        return merge_prompts(pos, list(neg))

    def _relevance(
        self, features: NDArray[np.floating], pos: list[str], neg: list[str], unit: bool = False
    ) -> NDArray[np.float64]:
        text = self.text.encode(pos + neg)
        sims = cosine_similarity(features, text, unit=unit)
        return softmax_relevance(sims, len(pos), self.config.query.temperature)

    def _map_relevance(self, pm: PointMap, pos: list[str], neg: list[str]) -> NDArray[np.float64]:
        """`_relevance` over the whole map, rows unchanged since the last call for these texts
        answered from `RelevanceCache`."""
        temperature = self.config.query.temperature
        key = (tuple(pos), tuple(neg), temperature)
        return self._relevance_cache.scores(pm, key, self.text.encode(pos + neg), len(pos), temperature)

    def query(self, positives: Sequence[str], negatives: Sequence[str] | None = None) -> QueryResult:
        with self._lock:
            pos, neg = self._prompts(positives, negatives, "query")
            pm = self.backend.point_map()
            scores = self._map_relevance(pm, pos, neg)
            return QueryResult(np.array(pm.points, dtype=np.float64), scores)

    def locate(
        self,
        text: str,
        negatives: Sequence[str] | None = None,
        eps: float | None = None,
        min_samples: int | None = None,
    ) -> list[Cluster]:
        q = self.config.query
        if not isinstance(text, str) or not text.strip() or len(text) > MAX_TEXT_CHARS:
            raise PerceptionError(
                f"locate: text must be a non-empty string of at most {MAX_TEXT_CHARS} characters, got {text!r:.80}"
            )
        eps = q.eps if eps is None else check_positive(eps, "locate: eps")
        min_samples = (
            q.min_samples if min_samples is None else int(check_positive(min_samples, "locate: min_samples", True))
        )
        with self._lock:
            clusters = self._locate_text(text.strip(), negatives, eps, min_samples)
            if clusters or not q.synonyms:
                return clusters
            # Another name for the same thing (lexicon: "spanner" -> "wrench"), labelled with
            # the word that located it, so later queries on the cluster use what works.
            for other in synonyms(text):
                clusters = self._locate_text(other, negatives, eps, min_samples)
                if clusters:
                    return clusters
            return []

    def _locate_text(self, text: str, negatives: Sequence[str] | None, eps: float, min_samples: int) -> list[Cluster]:
        q = self.config.query
        pos, neg = self._prompts([text], negatives, "locate")
        pm = self.backend.point_map()
        scores = self._map_relevance(pm, pos, neg)
        return cluster_points(
            pm.points,
            scores,
            text,
            eps,
            min_samples,
            scores >= q.threshold,
            q.max_cluster_points,
            weights=np.square(pm.resolution, dtype=np.float64),
        )

    def query_part(
        self,
        cluster: Cluster,
        part: str,
        negatives: Sequence[str] | None = None,
        eps: float = 0.01,
        min_samples: int | None = None,
    ) -> list[Cluster]:
        """Conditional part query (LERF-TOGO): restricted to the object's points (map points in
        its box grown by `part_margin` that answer `cluster.label` above the locate threshold),
        and to the finest resolution present there (wrist views);
        the part prompt competes with object-level negatives (`part_negatives`: "object",
        "things", ...). Not the object's own label: inside the object it wins everywhere, and
        the stray receptacle points left in the mask would then out-score the part. The score
        is normalised to [0, 1] over the object's points (min to max) before thresholding with
        `part_threshold`, so the part is found relative to the rest of the object."""
        q = self.config.query
        check_cluster(cluster)
        if not isinstance(part, str) or not part.strip() or len(part) > MAX_TEXT_CHARS:
            raise PerceptionError(
                f"query_part: part must be a non-empty string of at most {MAX_TEXT_CHARS} characters, got {part!r:.80}"
            )
        eps = check_positive(eps, "query_part: eps")
        min_samples = (
            q.part_min_samples
            if min_samples is None
            else int(check_positive(min_samples, "query_part: min_samples", True))
        )
        if negatives is None:
            negatives = list(q.part_negatives)
        with self._lock:
            pos, neg = self._prompts([part], negatives, "query_part")
            pm = self.backend.point_map()
            if len(pm) == 0:
                return []
            lower = np.asarray(cluster.lower) - q.part_margin
            upper = np.asarray(cluster.upper) + q.part_margin
            pts = pm.points
            inside = np.nonzero(np.all((pts >= lower) & (pts <= upper), axis=1))[0]
            if len(inside) < min_samples:
                return []
            if cluster.label.strip():
                # The object's own points: its box also holds the receptacle under it, which
                # would otherwise out-score the object for any part prompt.
                obj_pos, obj_neg = merge_prompts([cluster.label.strip()], list(q.negatives))
                is_object = self._relevance(pm.features[inside], obj_pos, obj_neg, pm.unit_features) >= q.threshold
                if is_object.sum() >= min_samples:
                    inside = inside[is_object]
            res = pm.resolution[inside]
            finest = inside[res <= res.min() * 1.5]
            if len(finest) >= min_samples:
                inside = finest
            scores = self._relevance(pm.features[inside], pos, neg, pm.unit_features)
            span = scores.max() - scores.min()
            relative = (scores - scores.min()) / span if span > 0 else np.zeros_like(scores)
            return cluster_points(
                pts[inside],
                scores,
                part.strip(),
                eps,
                min_samples,
                relative >= q.part_threshold,
                q.max_cluster_points,
                weights=np.square(pm.resolution[inside], dtype=np.float64),
            )

    # -- grid and geometry -----------------------------------------------------------------------
    def _grid_layers(self) -> GridLayers:
        pm = self.backend.point_map()
        if self._layers is None or self._layers[0] != pm.version:
            self._layers = (pm.version, grid_layers(pm, self.config.grid))
        return self._layers[1]

    def grid(self, affordances: Mapping[str, float] | None = None) -> SemanticGrid:
        if affordances is None:
            affordances = self.config.grid.affordances
        if not isinstance(affordances, Mapping):
            raise PerceptionError(f"grid: affordances must map text to cost, got {type(affordances).__name__}")
        if len(affordances) > MAX_TEXTS:
            raise PerceptionError(f"grid: {len(affordances)} affordances; one call takes at most {MAX_TEXTS}")
        costs: dict[str, float] = {}
        for text, value in affordances.items():
            if not isinstance(text, str) or not text.strip() or len(text) > MAX_TEXT_CHARS:
                raise PerceptionError(
                    f"grid: affordance text must be a non-empty string of at most "
                    f"{MAX_TEXT_CHARS} characters, got {text!r:.80}"
                )
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise PerceptionError(f"grid: affordances[{text!r}] must be a number, got {value!r}") from None
            if math.isnan(v) or v < 0:
                raise PerceptionError(f"grid: affordances[{text!r}] must be >= 0 (inf = lethal), got {value!r}")
            costs[text.strip()] = v
        with self._lock:
            layers = self._grid_layers()
            key = (self._layers[0] if self._layers else -1, tuple(sorted(costs.items())))
            if self._grid is not None and self._grid[0] == key:
                return self._grid[1]
            H, W = layers.occupancy.shape
            # Only observed cells can answer an affordance (`semantic_grid` reads the score
            # where `known`), and on a large map most cells are not: score those alone.
            seen = np.flatnonzero(layers.known)
            flat = layers.features.reshape(H * W, -1)[seen] if costs else None
            scores = {}
            for text in costs:
                pos, neg = merge_prompts([text], list(self.config.query.negatives))
                scores[text] = np.zeros(H * W)
                scores[text][seen] = self._relevance(flat, pos, neg)
                if math.isfinite(costs[text]):  # a region to keep off: recognised by its ground
                    scores[text] = np.maximum(scores[text], self._region_scores(layers, pos, neg))
            grid = semantic_grid(layers, scores, costs, self.config.grid)
            for array in (grid.occupancy, grid.known, grid.features, grid.cost):
                array.setflags(write=False)  # shared by every caller until the map changes
            self._grid = (key, grid)
            return grid

    def _region_scores(self, layers: GridLayers, pos: list[str], neg: list[str]) -> NDArray[np.float64]:
        """`perception.grid.region_scores` for one text (docs/perception.md, "Ground regions")."""
        vectors = self.text.encode(pos + neg)
        g = self.config.grid
        return region_scores(
            layers, vectors[0], vectors[1:], self.config.query.temperature, g.affordance_threshold, g.region_seed_cells
        )

    def distance(self, points: NDArray[np.float64], max_distance: float | None = None) -> NDArray[np.float64]:
        """Euclidean distance (m) to the nearest map point (inf on an empty map).

        `max_distance` (m): distances at or beyond it may come back as inf (those below are
        exact). A collision check only asks whether a point is nearer than a sphere's radius,
        and a bounded KD-tree search is 30-60x faster than an unbounded one from open space.
        """
        q = check_points(points, "distance")
        bound = np.inf if max_distance is None else check_positive(max_distance, "distance: max_distance")
        with self._lock:
            pm = self.backend.point_map()
            if self._tree is None or self._tree[0] != pm.version:
                # Not compacted: the map's walls are exact planes, and tight node boxes there
                # made queries 3-4x slower; the distances are the same either way.
                tree = (
                    cKDTree(np.asarray(pm.points, dtype=np.float64), balanced_tree=False, compact_nodes=False)
                    if len(pm)
                    else None
                )
                self._tree = (pm.version, tree)
            tree = self._tree[1]
            if tree is None:
                return np.full(len(q), np.inf)
            d, _ = tree.query(q, k=1, distance_upper_bound=bound)
            return np.asarray(d, dtype=np.float64)

    def stats(self) -> dict:
        """Map size and memory, for logs and the bench."""
        with self._lock:
            pm = self.backend.point_map()
            return {
                "backend": self.backend.name,
                "points": len(pm),
                "frames": len(self._frame_ids),
                "memory_bytes": self.backend.memory_bytes(),
                "version": pm.version,
            }


def make_backend(config: PerceptionConfig, dim: int, text: TextEncoder, teacher: Teacher) -> MapBackend:
    if config.backend == "projection":
        from perception.projection import ProjectionBackend

        return ProjectionBackend(dim, config.projection)
    if config.backend == "geff":
        try:
            from perception.geff import backend as geff_backend
        except ImportError as exc:
            raise PerceptionError(f"perception.backend: geff backend is not available ({exc})") from exc
        return geff_backend.make_backend(dict(config.geff), dim=dim, text=text, teacher=teacher)
    raise PerceptionError(f"perception.backend: unknown backend {config.backend!r}")


def _auth(cfg: PerceptionConfig) -> dict[str, str] | None:
    """The client's `{user, password}`, the password read from `password_file` if given."""
    if cfg.auth is None:
        return None
    password = cfg.auth.get("password")
    if password is None:
        try:
            with open(cfg.auth["password_file"], encoding="utf-8") as f:
                password = f.read(4096).strip()
        except OSError as exc:
            raise PerceptionError(f"perception.auth.password_file: cannot read: {exc.strerror or exc}") from None
    return {"user": cfg.auth["user"], "password": password}


def make_perception(config: dict | PerceptionConfig | None = None) -> PerceptionService:
    """The configured service: a Zenoh client when `connect` is set, else in-process.

    config: the mission's `perception:` mapping (see `perception.config.PerceptionConfig`).
    """
    cfg = parse_config(config)
    if cfg.connect:
        from perception.remote import RemotePerception

        return RemotePerception(cfg.connect, robot=cfg.robot, timeout=cfg.timeout, tls=cfg.tls, auth=_auth(cfg))
    text = make_text_encoder(cfg.text.model_dump(exclude_none=True))
    teacher = make_teacher(cfg.teacher, text)
    backend = make_backend(cfg, text.dim, text, teacher)
    return MapPerceptionService(backend, text, teacher, cfg)
