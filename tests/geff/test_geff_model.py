"""The model's pieces through their public interfaces: shapes, gradients, latents, config."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.geff import rendering
from perception.geff.config import GeffConfig
from perception.geff.encoder import grid_pixels
from perception.geff.latents import LatentCloud
from perception.geff.model import GeffModel


def test_a_frame_becomes_at_most_max_latents_points_on_its_surfaces(small_config, tensors, scene) -> None:  # type: ignore[no-untyped-def]
    model = GeffModel(small_config)
    cloud = model.encode(tensors[0])
    assert 0 < len(cloud) <= small_config.max_latents
    assert cloud.latents.shape == (len(cloud), small_config.cnn_channels + small_config.feature_dim)
    # Latent points are back-projected depth: they lie on the scene's surfaces.
    assert np.abs(scene.sdf(cloud.positions.detach().numpy().astype(np.float64))).max() < 0.05


def test_latents_carry_the_teacher_features_only_with_aux_input(small_config, tensors) -> None:  # type: ignore[no-untyped-def]
    off = GeffConfig(**{**small_config.to_dict(), "aux_input": False, "loss": small_config.loss})
    cloud = GeffModel(off).encode(tensors[0])
    assert cloud.latents.shape[1] == off.cnn_channels


def test_aux_input_without_teacher_features_is_a_clear_error(small_config, frames) -> None:  # type: ignore[no-untyped-def]
    from perception.geff.encoder import prepare_frame

    with pytest.raises(ValueError, match="teacher features"):
        GeffModel(small_config).encode(prepare_frame(frames[0], small_config, None))


def test_decoders_give_shapes_and_gradients_reach_every_part(small_config, tensors) -> None:  # type: ignore[no-untyped-def]
    model = GeffModel(small_config)
    cache = model.prepare(model.encode(tensors[0]).union(model.encode(tensors[1])))
    rows, cols = torch.tensor([5, 20, 30]), torch.tensor([5, 24, 40])
    o, d = rendering.frame_rays(tensors[2], rows, cols)
    t = rendering.uniform_samples(3, 0.1, 5.0, 16, "cpu")
    out = model.render(cache, o, d, t)
    assert (
        out.depth.shape == (3,) and out.colour.shape == (3, 3) and out.features.shape == (3, small_config.feature_dim)
    )
    (out.depth.sum() + out.colour.sum() + out.features.sum()).backward()
    for name in ("encoder.stem.0.weight", "geometry.normal.weight", "appearance.sem_out.weight", "log_sharpness"):
        grad = dict(model.named_parameters())[name].grad
        assert grad is not None and float(grad.abs().sum()) > 0, name


def test_sdf_is_differentiable_in_space(small_config, tensors) -> None:  # type: ignore[no-untyped-def]
    model = GeffModel(small_config)
    cache = model.prepare(model.encode(tensors[0]))
    x = (cache.cloud.positions[:10].detach() + 0.05).requires_grad_(True)
    (g,) = torch.autograd.grad(model.sdf(cache, x).sum(), x)
    assert g.shape == (10, 3) and torch.isfinite(g).all()


def _cloud(points: np.ndarray, order: np.ndarray | None = None) -> LatentCloud:
    n = len(points)
    return LatentCloud(
        torch.as_tensor(points, dtype=torch.float32),
        torch.arange(n, dtype=torch.float32)[:, None],
        torch.eye(3).expand(n, 3, 3).contiguous(),
        torch.as_tensor(np.arange(n) if order is None else order, dtype=torch.int64),
        torch.full((n,), 0.05),
    )


def test_union_is_incremental_and_newer_points_win_a_voxel() -> None:
    a = _cloud(np.array([[0.01, 0.01, 0.01], [1.0, 1.0, 1.0]]))
    b = _cloud(np.array([[0.02, 0.02, 0.02]]))
    both = a.union(b)
    assert len(both) == 3 and int(both.order[2]) > int(both.order[:2].max())
    merged = both.voxel_merge(0.1)
    assert len(merged) == 2
    assert np.allclose(sorted(merged.positions[:, 0].tolist()), [0.02, 1.0], atol=1e-6)


@given(st.lists(st.tuples(*[st.floats(-2, 2)] * 3), min_size=1, max_size=60), st.floats(0.01, 1.0))
@settings(max_examples=50, deadline=None)
def test_voxel_merge_leaves_one_point_per_occupied_voxel(pts, voxel) -> None:  # type: ignore[no-untyped-def]
    cloud = _cloud(np.array(pts, dtype=np.float32))
    merged = cloud.voxel_merge(voxel)
    keys = np.floor(cloud.positions.numpy().astype(np.float64) / voxel)
    assert len(merged) == len(np.unique(keys, axis=0))


@given(st.integers(8, 120), st.integers(8, 160), st.integers(1, 2000))
@settings(max_examples=50, deadline=None)
def test_grid_pixels_stay_inside_the_image_and_within_budget(h, w, count) -> None:  # type: ignore[no-untyped-def]
    rows, cols = grid_pixels((h, w), count)
    assert 1 <= len(rows) <= count
    assert int(rows.min()) >= 0 and int(rows.max()) < h and int(cols.min()) >= 0 and int(cols.max()) < w


def test_config_rejects_nonsense_and_unknown_keys() -> None:
    with pytest.raises(ValueError, match="near"):
        GeffConfig(near=2.0, far=1.0)
    with pytest.raises(ValueError, match="max_latents"):
        GeffConfig(max_latents=0)
    with pytest.raises(ValueError, match="bogus"):
        GeffConfig.from_dict({"bogus": 1}, where="x.pt")
    cfg = GeffConfig(hidden=16)
    assert GeffConfig.from_dict(cfg.to_dict()) == cfg
