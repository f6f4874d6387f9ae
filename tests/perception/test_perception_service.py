"""The perception service on the analytic kitchen: queries, locate, parts, grid, geometry, errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from perception_frames import HEAD_K

from drivers.camera import Segmentation
from perception.scoring import merge_prompts
from perception.service import MapPerceptionService, make_perception
from perception.synthetic import look_at
from perception.types import Cluster, PerceptionError, QueryResult, SemanticGrid


def test_query_scores_every_map_point_in_unit_range(scanned):
    r = scanned.query(["mug"])
    assert isinstance(r, QueryResult)
    assert r.points.shape == (len(scanned.point_map()), 3) and r.scores.shape == (r.points.shape[0],)
    assert r.points.dtype == np.float64 and 0.0 <= r.scores.min() and r.scores.max() <= 1.0


def test_query_is_highest_on_the_object_asked_for(scanned, kitchen):
    r = scanned.query(["person"])
    near_person = np.linalg.norm(r.points - kitchen.center_of("person"), axis=1) < 0.3
    assert r.scores[near_person].mean() > 0.8
    assert r.scores[~near_person].mean() < 0.2


def test_more_negatives_can_only_lower_the_positive_probability(scanned):
    few = scanned.query(["mug"], negatives=["object"])
    many = scanned.query(["mug"], negatives=["object", "counter", "table", "bowl"])
    assert np.all(many.scores <= few.scores + 1e-9)


def test_a_query_for_a_default_negative_is_not_cancelled_by_it(scanned):
    floor = scanned.query(["floor"])  # "floor" is also a default negative
    on_floor = np.abs(floor.points[:, 2]) < 0.02
    assert floor.scores[on_floor].mean() > 0.5


@pytest.mark.parametrize("text,label,tolerance", [("kitchen counter", "kitchen counter", 0.3), ("table", "table", 0.3)])
def test_locate_receptacle_near_ground_truth(scanned, kitchen, text, label, tolerance):
    best = scanned.locate(text)[0]
    assert isinstance(best, Cluster) and best.label == text
    assert np.linalg.norm(best.centroid[:2] - kitchen.center_of(label)[:2]) < tolerance
    assert np.all(best.lower <= best.centroid) and np.all(best.centroid <= best.upper)
    assert np.allclose(best.extent, best.upper - best.lower) and best.n_points == len(best.points)


def test_locate_open_vocabulary_cup_finds_the_mug(scanned, kitchen):
    best = scanned.locate("cup")[0]
    assert np.linalg.norm(best.centroid - kitchen.center_of("mug")) < 0.1


def test_locate_orders_clusters_best_first(text_encoder, kitchen_frames):
    from perception.service import make_perception

    svc = make_perception({"projection": {"far_depth": 0.0}})  # head voxels only: one voxel size
    for f in kitchen_frames[0]:
        svc.integrate(f)
    clusters = svc.locate("table")
    rank = [c.score**4 * len(c.points) for c in clusters]  # so area is proportional to the point count
    assert len(clusters) > 1 and rank == sorted(rank, reverse=True)


def test_locate_nothing_above_threshold_is_an_empty_list(scanned):
    assert scanned.locate("mug", min_samples=10**6) == []


def test_query_part_finds_the_handle_within_3_cm(scanned, kitchen):
    mug = scanned.locate("mug")[0]
    parts = scanned.query_part(mug, "handle")
    assert parts, "no handle found"
    assert np.linalg.norm(parts[0].centroid - kitchen.center_of("mug", "handle")) < 0.03
    assert parts[0].label == "handle"
    assert np.all(parts[0].points >= mug.lower - 0.031) and np.all(parts[0].points <= mug.upper + 0.031)


def test_query_part_outside_any_map_points_is_empty(scanned):
    far = Cluster(
        np.array([50.0, 50, 1]),
        np.zeros(3),
        np.array([50.0, 50, 1]),
        np.array([50.0, 50, 1]),
        1,
        1.0,
        "mug",
        np.zeros((1, 3)),
    )
    assert scanned.query_part(far, "handle") == []


def test_grid_layers_and_affordances(scanned, kitchen):
    g = scanned.grid()
    assert isinstance(g, SemanticGrid)
    H, W = g.shape
    assert g.features.shape == (H, W, scanned.text.dim) and g.cost.dtype == np.float32
    leg = kitchen.primitives[[p.part_label for p in kitchen.primitives].index("leg")].center
    assert g.occupancy[g.cell_of(leg[0], leg[1])]
    assert np.isinf(g.cost[g.cell_of(leg[0], leg[1])])
    # Lawn: costly but passable; person: lethal, and inflated beyond its footprint.
    lawn = g.cost[g.cell_of(1.0, 4.2)]
    assert 0 < lawn < np.inf
    px, py, _ = kitchen.center_of("person")
    assert np.isinf(g.cost[g.cell_of(px + 0.55, py)])
    free = g.cell_of(2.0, 3.5)
    assert g.known[free] and not g.occupancy[free] and g.cost[free] == 0


def test_grid_affordances_argument_replaces_the_defaults(scanned):
    g = scanned.grid({})
    # Without the lawn affordance the lawn is plain floor.
    assert g.cost[g.cell_of(1.0, 4.2)] == 0
    g2 = scanned.grid({"lawn": math.inf})
    assert np.isinf(g2.cost[g2.cell_of(1.0, 4.2)])


def test_distance_to_nearest_map_point(scanned, kitchen):
    top = kitchen.center_of("table", "table top")
    d = scanned.distance(np.array([[top[0], top[1], top[2] + 0.5], [top[0], top[1], top[2] + 0.02]]))
    assert d.shape == (2,)
    assert 0.4 < d[0] < 0.55 and d[1] < 0.05


def test_the_grid_is_the_one_every_cell_scored_would_give(scanned):
    """Cell features summed per occupied cell and affordances scored on observed cells only:
    bit for bit the grid of the full computation (every cell of the map in both)."""
    import scipy.sparse

    from perception.grid import grid_layers, semantic_grid

    affordances = {"lawn": 5.0, "person": math.inf, "table": 2.0}
    got = scanned.grid(affordances)
    pm, cfg = scanned.point_map(), scanned.config
    layers = grid_layers(pm, cfg.grid)
    H, W = layers.occupancy.shape
    # The per-cell sums as first written: one (all cells x points) product.
    res = cfg.grid.resolution
    near = np.asarray(pm.resolution) <= cfg.grid.max_point_size  # the far level stays out of the grid
    assert not near.all()
    points, features = pm.points[near], pm.features[near]
    xy = np.asarray(points[:, :2], dtype=np.float64)
    lo = np.floor((xy.min(axis=0) - cfg.grid.padding) / res) * res
    j = np.clip(((xy[:, 0] - lo[0]) / res).astype(np.int64), 0, W - 1)
    i = np.clip(((xy[:, 1] - lo[1]) / res).astype(np.int64), 0, H - 1)
    sums = np.zeros((H * W, pm.dim), np.float32)
    for start in range(0, len(points), 32768):
        c = (i * W + j)[start : start + 32768]
        S = scipy.sparse.csr_matrix((np.ones(len(c), np.float32), (c, np.arange(len(c)))), shape=(H * W, len(c)))
        sums += S @ np.asarray(features[start : start + 32768], dtype=np.float32)
    n_all = np.bincount(i * W + j, minlength=H * W)
    assert np.array_equal(layers.features.reshape(H * W, -1), sums / np.maximum(n_all, 1)[:, None].astype(np.float32))
    flat = layers.features.reshape(H * W, -1)
    scores = {}
    for text in affordances:
        pos, neg = merge_prompts([text], list(cfg.query.negatives))
        scores[text] = scanned._relevance(flat, pos, neg)
        if math.isfinite(affordances[text]):  # regions also by their ground (grid.region_scores)
            scores[text] = np.maximum(scores[text], scanned._region_scores(layers, pos, neg))
    expected = semantic_grid(layers, scores, affordances, cfg.grid)
    assert np.array_equal(got.cost, expected.cost) and np.array_equal(got.features, expected.features)
    assert np.isinf(got.cost).any() and (np.isfinite(got.cost) & (got.cost > 0)).any()


def test_bounded_distance_is_exact_below_the_bound_and_inf_beyond(scanned):
    """`max_distance` only lets far points come back as inf: nearer ones are the exact distance."""
    rng = np.random.default_rng(3)
    pts = rng.random((400, 3)) * [6.0, 5.0, 2.0]
    exact = scanned.distance(pts)
    for bound in (0.02, 0.1, 0.5):
        bounded = scanned.distance(pts, max_distance=bound)
        near = exact < bound
        assert np.array_equal(bounded[near], exact[near])
        assert np.all(np.isinf(bounded[~near]) | (bounded[~near] == exact[~near]))
    with pytest.raises(PerceptionError):
        scanned.distance(pts, max_distance=-1.0)


def _cells_near(g, x, y, radius):
    ii, jj = np.mgrid[0 : g.shape[0], 0 : g.shape[1]]
    cx, cy = g.origin_x + (jj + 0.5) * g.resolution, g.origin_y + (ii + 0.5) * g.resolution
    return np.hypot(cx - x, cy - y) < radius


def test_person_who_walks_away_leaves_the_grid_within_a_few_frames(text_encoder):
    from perception.synthetic import kitchen_scene

    scene = kitchen_scene()
    person = [p.object_label for p in scene.primitives].index("person")
    svc = make_perception({})
    eye, target = (1.2, 1.5, 1.0), (3.8, 1.2, 0.9)
    for i in range(5):  # the person stands there
        svc.integrate(scene.render(look_at(eye, (target[0], target[1] + 0.1 * i, target[2])), HEAD_K, f"a{i}", stamp=i))
    g = svc.grid()
    where = _cells_near(g, 3.8, 1.2, 0.3)
    assert g.occupancy[where].any() and np.isinf(g.cost[where]).all()
    scene.replace(person, center=(3.8, 4.5, 0.85))  # ... and walks to the far side
    gone_after = None
    for i in range(6):  # the robot keeps looking the same way
        svc.integrate(
            scene.render(look_at(eye, (target[0], target[1] + 0.1 * i, target[2])), HEAD_K, f"b{i}", stamp=10 + i)
        )
        g = svc.grid()
        where = _cells_near(g, 3.8, 1.2, 0.3)
        if not g.occupancy[where].any() and np.isfinite(g.cost[where]).all():
            gone_after = i + 1
            break
    assert gone_after is not None and gone_after <= 4
    p = np.asarray(svc.point_map().points)
    assert not np.any((np.linalg.norm(p[:, :2] - [3.8, 1.2], axis=1) < 0.3) & (p[:, 2] > 0.1))  # body carved


def test_a_person_no_longer_seen_is_forgotten_and_the_furniture_seen_as_long_ago_stays(text_encoder):
    # Nothing sees through where the person stood (the robot looks away): only their age can
    # clear them from the grid, where they are lethal.
    from perception.synthetic import kitchen_scene

    scene = kitchen_scene()
    svc = make_perception({})
    eye = (1.2, 1.5, 1.0)
    for i in range(3):  # the person, and the table beside them
        svc.integrate(scene.render(look_at(eye, (3.4, 1.5 + 0.1 * i, 0.8)), HEAD_K, f"a{i}", stamp=i))
    g = svc.grid()
    assert np.isinf(g.cost[_cells_near(g, 3.8, 1.2, 0.2)]).all()
    table_before = int((svc.query(["table"]).scores >= 0.5).sum())
    memory = svc.config.grid.transient_memory
    for i in range(3):  # the robot turns away, towards the lawn by the door
        stamp = 2 + memory * (i + 1) / 2
        svc.integrate(scene.render(look_at(eye, (0.5, 4.2, 0.0)), HEAD_K, f"b{i}", stamp=stamp))
    g = svc.grid()
    assert np.isfinite(g.cost[_cells_near(g, 3.8, 1.2, 0.2)]).all()  # forgotten
    p = np.asarray(svc.point_map().points)
    assert not np.any((np.linalg.norm(p[:, :2] - [3.8, 1.2], axis=1) < 0.2) & (p[:, 2] > 0.3))
    assert int((svc.query(["table"]).scores >= 0.5).sum()) >= 0.9 * table_before  # still mapped


def test_a_person_in_view_stays_mapped_however_long_they_stand_there(text_encoder):
    from perception.synthetic import kitchen_scene

    scene = kitchen_scene()
    svc = make_perception({})
    eye = (1.2, 1.5, 1.0)
    for i in range(6):
        svc.integrate(scene.render(look_at(eye, (3.8, 1.2 + 0.02 * i, 0.9)), HEAD_K, f"a{i}", stamp=3.0 * i))
    g = svc.grid()
    assert np.isinf(g.cost[_cells_near(g, 3.8, 1.2, 0.2)]).all()


def test_static_scene_is_not_carved_away(text_encoder, kitchen):
    svc = make_perception({})
    eye = (1.5, 2.5, 1.0)
    for i in range(6):
        svc.integrate(kitchen.render(look_at(eye, (2.5, 2.5 + 0.05 * i, 0.7)), HEAD_K, f"s{i}", stamp=i))
    pm = svc.point_map()
    top = kitchen.center_of("table", "table top")
    on_top = (np.linalg.norm(pm.points[:, :2] - top[:2], axis=1) < 0.3) & (pm.points[:, 2] > 0.3)
    assert on_top.sum() > 50 and np.all(np.abs(pm.points[on_top, 2] - 0.76) < 0.02)
    first = len(pm)
    for i in range(6, 10):
        svc.integrate(kitchen.render(look_at(eye, (2.5, 2.5, 0.7)), HEAD_K, f"s{i}", stamp=i))
    assert len(svc.point_map()) >= first * 0.98


def _frame(kitchen):
    return kitchen.render(look_at((1.5, 2.5, 1.0), (2.5, 2.5, 0.7)), HEAD_K, "bad", stamp=1.0)


BAD_FRAMES = {
    "depth float64": lambda f: dataclasses.replace(f, depth=f.depth.astype(np.float64)),
    "depth wrong shape": lambda f: dataclasses.replace(f, depth=f.depth[:-1]),
    "rgb float": lambda f: dataclasses.replace(f, rgb=f.rgb.astype(np.float32)),
    "rgb two channels": lambda f: dataclasses.replace(f, rgb=f.rgb[..., :2]),
    "all NaN depth": lambda f: dataclasses.replace(f, depth=np.full_like(f.depth, np.nan)),
    "inf depth": lambda f: dataclasses.replace(f, depth=np.where(f.depth > 2, np.inf, f.depth).astype(np.float32)),
    "negative depth": lambda f: dataclasses.replace(f, depth=-f.depth),
    "non-rigid pose": lambda f: dataclasses.replace(f, T_world_cam=f.T_world_cam * np.diag([2.0, 1, 1, 1])),
    "NaN pose": lambda f: dataclasses.replace(f, T_world_cam=np.full((4, 4), np.nan)),
    "pose 3x3": lambda f: dataclasses.replace(f, T_world_cam=np.eye(3)),
    "unknown camera": lambda f: dataclasses.replace(f, camera="belly"),
    "empty frame id": lambda f: dataclasses.replace(f, frame_id=""),
    "segmentation shape": lambda f: dataclasses.replace(
        f, segmentation=Segmentation(f.segmentation.ids[:10], f.segmentation.labels)
    ),
    "segmentation label": lambda f: dataclasses.replace(
        f, segmentation=Segmentation(f.segmentation.ids, {0: ("floor",)})
    ),
    "no segmentation for the simulated teacher": lambda f: dataclasses.replace(f, segmentation=None),
    "id missing from the label table": lambda f: dataclasses.replace(
        f, segmentation=Segmentation(f.segmentation.ids, {})
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_FRAMES))
def test_bad_frames_are_rejected_and_the_service_keeps_running(text_encoder, kitchen, name):
    svc = make_perception({})
    with pytest.raises(PerceptionError) as info:
        svc.integrate(BAD_FRAMES[name](_frame(kitchen)))
    assert "frame" in str(info.value) or "integrate" in str(info.value)
    assert len(svc.point_map()) == 0  # nothing half-integrated
    svc.integrate(_frame(kitchen))
    assert len(svc.point_map()) > 0 and svc.locate("table")


def test_not_a_frame_and_duplicate_frame_ids_are_rejected(text_encoder, kitchen):
    svc = make_perception({})
    with pytest.raises(PerceptionError, match="RGBDFrame"):
        svc.integrate("frame.png")  # type: ignore[arg-type]
    svc.integrate(_frame(kitchen))
    with pytest.raises(PerceptionError, match="already integrated"):
        svc.integrate(_frame(kitchen))


@pytest.mark.parametrize(
    "call",
    [
        lambda s: s.query("mug"),
        lambda s: s.query([]),
        lambda s: s.query(["mug", ""]),
        lambda s: s.query(["mug"], negatives="ceiling"),
        lambda s: s.locate(""),
        lambda s: s.locate("mug", eps=-1),
        lambda s: s.locate("mug", min_samples=0),
        lambda s: s.locate("mug", eps=float("nan")),
        lambda s: s.query_part("mug", "handle"),
        lambda s: s.query_part(s.locate("mug")[0], ""),
        lambda s: s.grid({"lawn": -1.0}),
        lambda s: s.grid({"lawn": "high"}),
        lambda s: s.grid(["lawn"]),
        lambda s: s.distance(np.zeros((3, 2))),
        lambda s: s.distance(np.array([[np.nan, 0, 0]])),
        lambda s: s.distance(np.zeros((2, 3), dtype=np.int64)),
    ],
)
def test_bad_query_arguments_raise_perception_error(scanned, call):
    n = len(scanned.point_map())
    with pytest.raises(PerceptionError):
        call(scanned)
    assert len(scanned.point_map()) == n and scanned.locate("table")


def test_reset_forgets_the_map_and_frame_ids(text_encoder, kitchen):
    svc = make_perception({})
    svc.integrate(_frame(kitchen))
    svc.reset()
    assert len(svc.point_map()) == 0
    assert svc.locate("table") == [] and np.all(np.isinf(svc.distance(np.zeros((1, 3)))))
    assert svc.grid().shape == (1, 1)
    svc.integrate(_frame(kitchen))  # the same id is fine after a reset
    assert len(svc.point_map()) > 0


def test_make_perception_config_errors_name_the_key():
    with pytest.raises(PerceptionError, match=r"perception\.projection\.voxel_sise"):
        make_perception({"projection": {"voxel_sise": 0.02}})
    with pytest.raises(PerceptionError, match=r"perception\.backend"):
        make_perception({"backend": "octomap"})
    with pytest.raises(PerceptionError, match=r"perception\.connect"):
        make_perception({"connect": "127.0.0.1:7447"})


def test_teacher_and_text_spaces_must_match(text_encoder):
    from perception.projection import ProjectionBackend
    from perception.teachers import SimulatedTeacher

    class Other:
        name, dim = "other", 8

    with pytest.raises(PerceptionError, match="384"):
        MapPerceptionService(ProjectionBackend(8), text_encoder, Other())  # type: ignore[arg-type]
    assert SimulatedTeacher(text_encoder).dim == text_encoder.dim


def test_incremental_relevance_is_the_fresh_computation_within_1e_5(text_encoder, kitchen_frames):
    """Queries and locates answer from per-text scores kept between calls, re-scoring only the
    rows the map changed (frames added, voxels carved away and their rows refilled, a reset):
    every answer is within 1e-5 of scoring the whole map afresh (a cosine may differ in its last
    float32 bit where BLAS takes another kernel for a block of rows; the softmax's 1/temperature
    magnifies that to ~1e-6), and only changed rows are scored again."""
    from perception.scoring import cosine_similarity, softmax_relevance
    from perception.synthetic import kitchen_scene

    scene = kitchen_scene()
    person = [p.object_label for p in scene.primitives].index("person")
    svc = make_perception({})
    head, _ = kitchen_frames
    cache = svc._relevance_cache

    def fresh(texts: list[str]) -> np.ndarray:
        pos, neg = svc._prompts(texts, None, "test")
        pm = svc.point_map()
        sims = cosine_similarity(pm.features, text_encoder.encode(pos + neg), unit=pm.unit_features)
        return softmax_relevance(sims, len(pos), svc.config.query.temperature)

    def check(texts: list[str]) -> None:
        got = svc.query(texts).scores
        np.testing.assert_allclose(got, fresh(texts), rtol=0, atol=1e-5)
        got[:] = -1  # a copy: the cache is not the caller's array
        np.testing.assert_allclose(svc.query(texts).scores, fresh(texts), rtol=0, atol=1e-5)

    for f in head[:4]:
        svc.integrate(f)
    check(["mug"])
    check(["counter", "table"])
    eye, target = (1.2, 1.5, 1.0), (3.8, 1.2, 0.9)
    for i in range(3):
        svc.integrate(scene.render(look_at(eye, target), HEAD_K, f"p{i}", stamp=5 + i))
        check(["mug"])
    scored = cache.rows_scored
    svc.query(["mug"])
    assert cache.rows_scored == scored  # same map, same texts: nothing scored
    scene.replace(person, center=(3.8, 4.5, 0.85))  # the person leaves: carving removes rows
    n_before = len(svc.point_map())
    for i in range(4):
        svc.integrate(scene.render(look_at(eye, target), HEAD_K, f"q{i}", stamp=10 + i))
        scored = cache.rows_scored
        check(["mug"])
        assert cache.rows_scored - scored < len(svc.point_map())  # only the changed rows
    assert len(svc.point_map()) != n_before
    check(["counter", "table"])  # an older entry catches up over several changes
    store = svc.backend.store  # rows removed from the middle: the last rows move into the holes
    store.remove(np.random.default_rng(0).choice(store.n - 500, 300, replace=False))
    check(["mug"])
    for k in range(10):  # more text sets than the cache keeps
        svc.query([f"thing {k}"])
    check(["mug"])
    cups = svc.locate("cup")
    svc._relevance_cache.clear()
    assert [c.points.shape for c in svc.locate("cup")] == [c.points.shape for c in cups]
    svc.reset()
    svc.integrate(head[5])
    check(["mug"])


@pytest.mark.parametrize("unit", [True, False])
def test_the_grid_of_a_map_with_a_far_level_is_the_grid_of_its_near_points(unit):
    """Far (coarse) points interleaved with near ones change nothing in the grid, bit for bit,
    whether the features are read in place (unit float32) or gathered and normalised."""
    from perception.config import GridConfig
    from perception.grid import grid_layers
    from perception.pointmap import PointMap

    rng = np.random.default_rng(3)
    n = 70_000  # more than one block of points
    points = np.column_stack([rng.uniform(0, 6, n), rng.uniform(0, 5, n), rng.uniform(-0.1, 1.5, n)]).astype(np.float32)
    features = rng.normal(size=(n, 8)).astype(np.float32)
    if unit:
        features /= np.linalg.norm(features, axis=1, keepdims=True)
    cfg = GridConfig()
    resolution = np.where(rng.random(n) < 0.1, 0.05, 0.03).astype(np.float32)
    assert (resolution > cfg.max_point_size).any() and (resolution <= cfg.max_point_size).any()
    near = resolution <= cfg.max_point_size
    mixed = grid_layers(PointMap(points, features, resolution, 1, 0.0, unit), cfg)
    alone = grid_layers(PointMap(points[near], features[near], resolution[near], 1, 0.0, unit), cfg)
    for name in ("occupancy", "known", "features", "ground_cells", "ground_features"):
        assert np.array_equal(getattr(mixed, name), getattr(alone, name)), name
