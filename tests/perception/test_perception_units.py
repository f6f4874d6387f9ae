"""Unit behaviour of the text encoder, the simulated teacher, the voxel store and scoring."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from drivers.camera import CameraIntrinsics, RGBDFrame, Segmentation
from perception.config import ProjectionConfig
from perception.encoders import make_text_encoder
from perception.projection import ProjectionBackend, VoxelStore, pack_keys, unpack_keys
from perception.scoring import cosine_similarity, merge_prompts, softmax_relevance
from perception.teachers import SimulatedTeacher, TeacherFeatures
from perception.text import (
    CachedTextEncoder,
    EmbeddingStore,
    cache_dir,
    sentence_transformer_encoder,
)
from perception.types import PerceptionError

# -- text -----------------------------------------------------------------------------------


def test_minilm_embeddings_are_unit_float32_and_cached(text_encoder):
    e = text_encoder.encode(["cup", "mug", "table"])
    assert e.dtype == np.float32 and e.shape == (3, text_encoder.dim) == (3, 384)
    assert np.allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    size = text_encoder.cache_size
    again = text_encoder.encode(["mug"])
    assert text_encoder.cache_size == size and np.array_equal(again[0], e[1])
    assert make_text_encoder() is text_encoder  # one model per process


def test_minilm_knows_a_cup_is_a_mug(text_encoder):
    cup, mug, table, person = text_encoder.encode(["cup", "mug", "table", "person"])
    assert cup @ mug > cup @ table and cup @ mug > cup @ person


@pytest.mark.parametrize("bad", ["mug", ["mug", ""], [3], ["  "]])
def test_encoder_rejects_bad_texts(text_encoder, bad):
    with pytest.raises(PerceptionError):
        text_encoder.encode(bad)


def test_cached_encoder_checks_the_embedding_shape_and_embeds_each_text_once():
    calls = []

    def embed(texts):
        calls.append(list(texts))
        return np.ones((len(texts), 4))

    enc = CachedTextEncoder("fake", 4, embed)
    enc.encode(["a", "b", "a"])
    enc.encode(["b", "c"])
    assert calls == [["a", "b"], ["c"]]
    bad = CachedTextEncoder("bad", 5, embed)
    with pytest.raises(PerceptionError, match="shape"):
        bad.encode(["x"])


def test_the_embedding_store_answers_each_exact_batch_with_the_same_bits(tmp_path):
    calls = []

    def embed(texts):
        calls.append(list(texts))
        return np.random.default_rng(len(calls)).random((len(texts), 4)).astype(np.float32)

    store = EmbeddingStore(tmp_path / "m")
    first = CachedTextEncoder("fake", 4, embed, store).encode(["a", "b"])
    again = CachedTextEncoder("fake", 4, embed, store).encode(["a", "b"])  # a new process, say
    assert calls == [["a", "b"]] and np.array_equal(first, again) and store.hits == 1
    CachedTextEncoder("fake", 4, embed, store).encode(["b", "a"])  # another batch: the model again
    assert calls[-1] == ["b", "a"]
    for f in (tmp_path / "m").glob("*.npz"):
        f.write_bytes(b"damaged")
    CachedTextEncoder("fake", 4, embed, store).encode(["a", "b"])
    assert calls[-1] == ["a", "b"] and len(calls) == 3  # a damaged file is a miss, not an error


def test_the_cache_is_off_when_asked(monkeypatch, tmp_path):
    monkeypatch.setenv("GEFF_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    monkeypatch.setenv("GEFF_TEXT_CACHE", "0")
    assert cache_dir() is None


@pytest.mark.slow
def test_a_warm_store_gives_the_models_bits_without_loading_it(tmp_path, text_encoder):
    texts = ["a mug on the counter", "handle", "floor"]
    cold = sentence_transformer_encoder(store_root=tmp_path)
    expected = cold.encode(texts)
    warm = sentence_transformer_encoder(store_root=tmp_path)
    assert warm.store.warm and warm.dim == cold.dim == 384
    got = warm.encode(texts)
    assert np.array_equal(got, expected) and warm.store.hits == 1 and warm.store.misses == 0
    assert cold.loader.started and not warm.loader.started
    # What the store holds is what the model gives for that batch (no store at all).
    plain = sentence_transformer_encoder(store_root=None)
    assert np.array_equal(plain.encode(texts), expected)


def test_unknown_text_encoder_kind_is_an_error():
    with pytest.raises(PerceptionError, match="unknown text encoder"):
        make_text_encoder({"kind": "word2vec"})
    with pytest.raises(PerceptionError, match="model_path"):
        make_text_encoder({"kind": "sentence-transformers"})


# -- teacher ----------------------------------------------------------------------------------


def _frame(ids: np.ndarray, labels: dict, fid: str = "f") -> RGBDFrame:
    H, W = ids.shape
    return RGBDFrame(
        np.zeros((H, W, 3), np.uint8),
        np.ones((H, W), np.float32),
        CameraIntrinsics.from_hfov(W, H, 60),
        np.eye(4),
        0.0,
        fid,
        segmentation=Segmentation(ids.astype(np.int32), labels),
    )


def test_teacher_patch_features_mix_object_and_part_labels(text_encoder):
    ids = np.zeros((16, 24), np.int32)
    ids[:, 12:] = 1
    teacher = SimulatedTeacher(text_encoder, patch_px=4, noise=0, blur=0)
    tf = teacher.features(_frame(ids, {0: ("mug", "handle"), 1: ("table", "table")}))
    assert tf.features.shape == (4, 6, 384) and tf.grid_shape == (4, 6)
    mug, handle, table = text_encoder.encode(["mug", "handle", "table"])
    expected = 0.65 * mug + 0.35 * handle
    assert np.allclose(tf.features[0, 0], expected / np.linalg.norm(expected), atol=1e-5)
    assert np.allclose(tf.features[0, 5], table, atol=1e-5)


def test_teacher_noise_is_seeded_per_frame(text_encoder):
    ids = np.zeros((16, 16), np.int32)
    labels = {0: ("mug", "body")}
    teacher = SimulatedTeacher(text_encoder, patch_px=8, noise=0.5)
    a1 = teacher.features(_frame(ids, labels, "a")).features
    a2 = teacher.features(_frame(ids, labels, "a")).features
    b = teacher.features(_frame(ids, labels, "b")).features
    assert np.array_equal(a1, a2) and not np.allclose(a1, b)
    assert np.allclose(np.linalg.norm(a1, axis=-1), 1.0, atol=1e-5)


def test_teacher_blur_bleeds_across_a_boundary(text_encoder):
    ids = np.zeros((8, 64), np.int32)
    ids[:, 32:] = 1
    labels = {0: ("floor", "floor"), 1: ("person", "person")}
    person = text_encoder.encode(["person"])[0]
    sharp = SimulatedTeacher(text_encoder, patch_px=8, noise=0, blur=0).features(_frame(ids, labels))
    blurred = SimulatedTeacher(text_encoder, patch_px=8, noise=0, blur=1.0).features(_frame(ids, labels))
    assert blurred.features[0, 3] @ person > sharp.features[0, 3] @ person + 0.05


def test_teacher_needs_segmentation_and_known_ids(text_encoder):
    teacher = SimulatedTeacher(text_encoder)
    f = _frame(np.zeros((8, 8), np.int32), {})
    with pytest.raises(PerceptionError, match="label table"):
        teacher.features(f)
    with pytest.raises(PerceptionError, match="segmentation"):
        teacher.features(RGBDFrame(f.rgb, f.depth, f.intrinsics, f.T_world_cam, 0.0, "x"))


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 60), st.integers(1, 60), st.integers(1, 12), st.integers(1, 12))
def test_every_pixel_maps_to_a_patch_in_order(H, W, hp, wp):
    tf = TeacherFeatures(np.zeros((hp, wp, 1), np.float32), (H, W))
    r, c = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    idx = tf.patch_index(r.ravel(), c.ravel()).reshape(H, W)
    assert idx.min() >= 0 and idx.max() < hp * wp
    assert np.all(np.diff(idx // wp, axis=0) >= 0) and np.all(np.diff(idx % wp, axis=1) >= 0)
    if H >= hp and W >= wp:  # every patch gets pixels
        assert len(np.unique(idx)) == hp * wp


# -- voxel store --------------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(-(2**19) + 1, 2**19 - 1),
            st.integers(-(2**19) + 1, 2**19 - 1),
            st.integers(-(2**19) + 1, 2**19 - 1),
        ),
        min_size=1,
        max_size=20,
    ),
    st.integers(0, 3),
)
def test_voxel_keys_round_trip(coords, level):
    c = np.array(coords, np.int64)
    back, lv = unpack_keys(pack_keys(c, level))
    assert np.array_equal(back, c) and np.all(lv == level)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["add", "remove"]), st.lists(st.integers(0, 60), min_size=1, max_size=25)),
        min_size=1,
        max_size=12,
    )
)
def test_store_index_stays_consistent_under_adds_and_removals(ops):
    store = VoxelStore(dim=2, max_voxels=1000, feature_dtype="float32")
    alive: set[int] = set()
    for t, (op, ids) in enumerate(ops):
        keys = np.unique(np.array(ids, np.int64))
        if op == "add":
            n = len(keys)
            store.add(keys, np.zeros((n, 3)), np.ones((n, 2), np.float32), np.ones(n), 0.03, float(t))
            alive |= set(keys.tolist())
        else:
            rows, found = store.lookup(keys)
            store.remove(rows[found])
            alive -= set(keys.tolist())
        assert store.n == len(alive)
        assert set(store.key[: store.n].tolist()) == alive
        rows, found = store.lookup(store.key[: store.n])
        assert found.all() and np.array_equal(rows, np.arange(store.n))


def _store_state(store: VoxelStore) -> list[bytes]:
    n = store.n
    return [np.ascontiguousarray(getattr(store, a)[:n]).tobytes() for a in store._arrays()]  # noqa: SLF001


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.lists(st.integers(0, 40), min_size=1, max_size=30, unique=True), min_size=1, max_size=6),
    st.integers(0, 2**32 - 1),
)
def test_store_gives_the_same_map_in_known_first_order_as_in_any_order(frames, seed):
    rng = np.random.default_rng(seed)
    given_order = VoxelStore(dim=5, max_voxels=30, feature_dtype="float32", min_update=0.2)
    preferred = VoxelStore(dim=5, max_voxels=30, feature_dtype="float32", min_update=0.2)
    for t, ids in enumerate(frames):
        keys = np.array(ids, np.int64)
        n = len(keys)
        pos, feat = rng.normal(size=(n, 3)), rng.normal(size=(n, 5)).astype(np.float32)
        weight = rng.integers(1, 40, n).astype(np.float64)
        given_order.add(keys, pos, feat.copy(), weight, 0.03, float(t))
        order, n_known = preferred.known_first(keys)
        assert sorted(order.tolist()) == list(range(n))
        _, found = preferred.lookup(keys[order])
        assert found[:n_known].all() and not found[n_known:].any()
        preferred.add(keys[order], pos[order], feat[order], weight[order], 0.03, float(t))
        assert _store_state(preferred) == _store_state(given_order)  # bit for bit, rows included


def test_store_is_bounded_and_evicts_the_least_recently_seen():
    store = VoxelStore(dim=2, max_voxels=1000, feature_dtype="float32")
    for t in range(5):
        keys = np.arange(t * 400, (t + 1) * 400, dtype=np.int64)
        store.add(keys, np.zeros((400, 3)), np.ones((400, 2), np.float32), np.ones(400), 0.03, float(t))
        assert store.n <= 1000
    kept = set(store.key[: store.n].tolist())
    assert store.n == 1000 and set(range(1200, 2000)) <= kept  # the two latest frames, whole
    assert not kept & set(range(0, 800))  # nothing of the two oldest


def test_store_features_follow_new_observations_and_stay_unit():
    store = VoxelStore(dim=2, max_voxels=1000, feature_dtype="float32", max_weight=10, min_update=0.2)
    k = np.array([7], np.int64)
    store.add(k, np.zeros((1, 3)), np.array([[1.0, 0.0]], np.float32), np.array([10.0]), 0.03, 0.0)
    for t in range(1, 15):
        store.add(k, np.zeros((1, 3)), np.array([[0.0, 1.0]], np.float32), np.array([1.0]), 0.03, float(t))
    f = store.feat[0]
    assert np.isclose(np.linalg.norm(f), 1.0) and f[1] > 0.95


def _plane_frame(depth_value: float, fid: str, T: np.ndarray | None = None) -> RGBDFrame:
    K = CameraIntrinsics.from_hfov(64, 48, 60)
    return RGBDFrame(
        np.zeros((48, 64, 3), np.uint8),
        np.full((48, 64), depth_value, np.float32),
        K,
        np.eye(4) if T is None else T,
        0.0,
        fid,
        segmentation=Segmentation(np.zeros((48, 64), np.int32), {0: ("wall", "wall")}),
    )


def test_wrist_frames_make_finer_voxels(text_encoder):
    teacher = SimulatedTeacher(text_encoder, noise=0)
    backend = ProjectionBackend(384, ProjectionConfig())
    f = _plane_frame(0.5, "h")
    backend.integrate(f, teacher.features(f))
    coarse = len(backend.point_map())
    backend.reset()
    w = RGBDFrame(f.rgb, f.depth, f.intrinsics, f.T_world_cam, 0.0, "w", camera="wrist", segmentation=f.segmentation)
    backend.integrate(w, teacher.features(w))
    pm = backend.point_map()
    assert len(pm) > 5 * coarse and np.allclose(pm.resolution, 0.005)  # here one voxel per pixel


def test_a_wall_that_moves_back_is_carved_from_its_old_place(text_encoder):
    teacher = SimulatedTeacher(text_encoder, noise=0)
    backend = ProjectionBackend(384, ProjectionConfig())
    for i in range(3):
        f = _plane_frame(1.0, f"near{i}")
        backend.integrate(f, teacher.features(f))
    for i in range(3):
        f = _plane_frame(2.0, f"far{i}")
        backend.integrate(f, teacher.features(f))
    z = np.asarray(backend.point_map().points)[:, 2]
    assert np.all(z > 1.9)


def test_invalid_depth_never_carves(text_encoder):
    teacher = SimulatedTeacher(text_encoder, noise=0)
    backend = ProjectionBackend(384, ProjectionConfig())
    f = _plane_frame(1.0, "a")
    backend.integrate(f, teacher.features(f))
    n = len(backend.point_map())
    for i in range(5):
        g = _plane_frame(0.0, f"z{i}")
        g.depth[0, 0] = 3.0  # one valid pixel far away, in a corner
        backend.integrate(g, teacher.features(g))
    assert len(backend.point_map()) >= n - 5


# -- scoring ------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(0, 4), st.floats(0.01, 1.0), st.integers(0, 2**31 - 1))
@example(3, 4, 0.022, 1)  # once failed on float32 round-off at a 1e-9 tolerance
def test_relevance_is_a_probability_and_more_negatives_lower_it(n_pos, n_neg, temperature, seed):
    rng = np.random.default_rng(seed)
    sims = rng.uniform(-1, 1, (20, n_pos + n_neg + 1)).astype(np.float32)
    s = softmax_relevance(sims[:, :-1], n_pos, temperature)
    assert np.all((s >= 0) & (s <= 1 + 1e-9))
    s_more = softmax_relevance(sims, n_pos, temperature)
    # float32 sums: a negative whose exp underflows to nothing can still move the last bit
    assert np.all(s_more <= s + 1e-6)
    if n_neg == 0:
        assert np.allclose(s, 1.0)


def test_cosine_similarity_handles_zero_rows_and_float16():
    text = np.array([[1.0, 0.0], [0.0, 1.0]], np.float32)
    f = np.array([[2.0, 0.0], [0.0, 0.0], [1.0, 1.0]], np.float16)
    c = cosine_similarity(f, text)
    assert np.allclose(c, [[1, 0], [0, 0], [2**-0.5, 2**-0.5]], atol=1e-3)


def test_negatives_that_repeat_a_positive_are_dropped():
    assert merge_prompts(["floor", "floor"], ["Floor", "wall", "wall"]) == (["floor"], ["wall"])
