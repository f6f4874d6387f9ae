"""The remote service's wire format: round trips for every value, clear errors for bad bytes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation
from perception import codec
from perception.types import Cluster, PerceptionError, QueryResult, SemanticGrid

DTYPES = ["bool", "uint8", "int32", "int64", "float16", "float32", "float64"]
arrays = st.sampled_from(DTYPES).flatmap(
    lambda dt: hnp.arrays(np.dtype(dt), hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5))
)
json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**9), 10**9)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=10,
)


@settings(max_examples=60, deadline=None)
@given(
    st.dictionaries(st.text(min_size=1, max_size=6).filter(lambda k: k != "arrays"), json_values, max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=6), arrays, max_size=4),
)
def test_any_header_and_arrays_round_trip(header, named):
    h, a = codec.decode(codec.encode(header, named))
    assert h == header
    assert set(a) == set(named)
    for k, v in named.items():
        assert a[k].dtype == v.dtype and a[k].shape == v.shape
        assert np.array_equal(a[k], v, equal_nan=v.dtype.kind == "f")


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=64))
def test_random_bytes_are_rejected_cleanly(data):
    with pytest.raises(PerceptionError):
        codec.decode(data)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 200))
def test_truncated_messages_are_rejected(cut):
    msg = codec.encode({"x": 1}, {"a": np.arange(20, dtype=np.float32)})
    if cut >= len(msg):
        return
    with pytest.raises(PerceptionError):
        codec.decode(msg[:cut])


def test_object_arrays_and_pickles_are_refused():
    with pytest.raises(PerceptionError, match="dtype"):
        codec.encode({}, {"a": np.array([object()], dtype=object)})
    bad = codec.encode({}, {"a": np.zeros(2)}).replace(b'"float64"', b'"object" ')
    with pytest.raises(PerceptionError):
        codec.decode(bad)


def test_nan_in_a_header_is_an_error_not_invalid_json():
    with pytest.raises(PerceptionError, match="JSON"):
        codec.encode({"stamp": float("nan")})


def test_frame_round_trip_keeps_everything():
    K = CameraIntrinsics.from_hfov(8, 6, 87)
    rng = np.random.default_rng(0)
    f = RGBDFrame(
        rgb=rng.integers(0, 255, (6, 8, 3), dtype=np.uint8),
        depth=rng.random((6, 8), dtype=np.float32),
        intrinsics=K,
        T_world_cam=np.eye(4),
        stamp=1.5,
        frame_id="head-1",
        camera="head",
        segmentation=Segmentation(
            rng.integers(-1, 2, (6, 8)).astype(np.int32), {0: ("mug", "handle"), 1: ("table", "top")}
        ),
    )
    g = codec.frame_from_parts(*codec.decode(codec.encode(*codec.frame_parts(f))))
    assert g.intrinsics == f.intrinsics and g.frame_id == f.frame_id and g.camera == f.camera and g.stamp == f.stamp
    assert (
        np.array_equal(g.rgb, f.rgb)
        and np.array_equal(g.depth, f.depth)
        and np.array_equal(g.T_world_cam, f.T_world_cam)
    )
    assert np.array_equal(g.segmentation.ids, f.segmentation.ids) and g.segmentation.labels == f.segmentation.labels


def test_clusters_grid_query_and_affordances_round_trip():
    rng = np.random.default_rng(1)
    clusters = [
        Cluster(
            rng.random(3), rng.random(3), rng.random(3), rng.random(3), n, 0.5 + n / 10, f"c{n}", rng.random((n, 3))
        )
        for n in (1, 4)
    ]
    back = codec.clusters_from_parts(*codec.decode(codec.encode(*codec.clusters_parts(clusters))))
    for a, b in zip(clusters, back):
        assert a.label == b.label and a.n_points == b.n_points and a.score == b.score
        for name in ("centroid", "extent", "lower", "upper", "points"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
    assert codec.clusters_from_parts(*codec.decode(codec.encode(*codec.clusters_parts([])))) == []
    grid = SemanticGrid(
        0.5,
        -1.0,
        0.05,
        rng.random((3, 4)) > 0.5,
        rng.random((3, 4)) > 0.2,
        rng.random((3, 4, 2)).astype(np.float32),
        np.array([[0, np.inf, 1, 2]] * 3, np.float32),
        7.0,
    )
    g = codec.grid_from_parts(*codec.decode(codec.encode(*codec.grid_parts(grid))))
    assert (g.origin_x, g.origin_y, g.resolution, g.stamp) == (0.5, -1.0, 0.05, 7.0)
    assert np.array_equal(g.cost, grid.cost) and np.array_equal(g.features, grid.features)
    q = QueryResult(rng.random((5, 3)), rng.random(5))
    q2 = codec.query_from_parts(*codec.decode(codec.encode(*codec.query_parts(q))))
    assert np.array_equal(q.points, q2.points) and np.array_equal(q.scores, q2.scores)
    aff = {"person": float("inf"), "lawn": 5.0}
    assert codec.affordance_from_parts(*codec.decode(codec.encode(*codec.affordance_parts(aff)))) == aff
    assert codec.affordance_from_parts(*codec.decode(codec.encode(*codec.affordance_parts(None)))) is None
