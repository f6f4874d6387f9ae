"""Rendering math: NeuS opacity, compositing and importance sampling against analytic SDFs."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.geff import rendering


def _plane_depth(depth: float, sharpness: float, n: int = 256, near: float = 0.05, far: float = 8.0) -> float:
    t = rendering.uniform_samples(1, near, far, n, "cpu")
    sdf = depth - t  # a fronto-parallel wall at z = depth: distance along the ray, + in front
    w = rendering.composite_weights(rendering.neus_alpha(sdf, torch.tensor(sharpness)))
    return float(rendering.render_depth(w, t, far)[0])


@given(depth=st.floats(0.3, 6.0), sharpness=st.floats(200.0, 2000.0))
@settings(max_examples=40, deadline=None)
def test_rendered_depth_of_an_analytic_plane_is_its_distance(depth: float, sharpness: float) -> None:
    assert abs(_plane_depth(depth, sharpness) - depth) < 0.02


def test_opacity_is_zero_in_front_of_and_behind_a_surface_and_weights_sum_to_one() -> None:
    t = torch.linspace(0.1, 4.0, 400)[None]
    sdf = 2.0 - t
    alpha = rendering.neus_alpha(sdf, torch.tensor(500.0))
    w = rendering.composite_weights(alpha)
    mids = 0.5 * (t[:, 1:] + t[:, :-1])
    assert float(alpha[mids < 1.8].max()) < 1e-3
    assert abs(float(w.sum()) - 1.0) < 1e-3
    assert float(w[mids > 2.2].sum()) < 1e-3


def test_an_empty_ray_reads_as_far() -> None:
    t = torch.linspace(0.1, 4.0, 64)[None]
    w = rendering.composite_weights(rendering.neus_alpha(torch.full_like(t, 5.0), torch.tensor(100.0)))
    assert abs(float(rendering.render_depth(w, t, 8.0)[0]) - 8.0) < 1e-3


def test_the_first_surface_along_a_ray_wins() -> None:
    t = torch.linspace(0.1, 6.0, 600)[None]
    sdf = torch.minimum((1.5 - t).abs(), (3.0 - t).abs()) * torch.where((t > 1.5) & (t < 3.0), -1.0, 1.0)
    w = rendering.composite_weights(rendering.neus_alpha(sdf, torch.tensor(800.0)))
    assert abs(float(rendering.render_depth(w, t, 8.0)[0]) - 1.5) < 0.02


def test_importance_samples_concentrate_where_the_weights_are() -> None:
    t = rendering.uniform_samples(1, 0.1, 8.0, 48, "cpu")
    w = rendering.composite_weights(rendering.neus_alpha(3.3 - t, torch.tensor(300.0)))
    fine = rendering.sample_pdf(t, w, 24)
    assert bool(torch.all(fine[:, 1:] >= fine[:, :-1]))
    assert float(((fine - 3.3).abs() < 0.3).float().mean()) > 0.9


def test_frame_rays_have_unit_camera_z_so_t_is_depth(tensors) -> None:  # type: ignore[no-untyped-def]
    ft = tensors[0]
    rows, cols = torch.tensor([0, 10, 35]), torch.tensor([0, 20, 47])
    o, d = rendering.frame_rays(ft, rows, cols)
    d_cam = d @ ft.T_world_cam[:3, :3]
    np.testing.assert_allclose(d_cam[:, 2].numpy(), 1.0, atol=1e-5)
    np.testing.assert_allclose(o.numpy(), ft.T_world_cam[:3, 3].expand(3, 3).numpy(), atol=1e-6)
