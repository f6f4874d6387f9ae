"""GeFF field fidelity (issue 17): bounded rays, the edge cut, error diagnostics, the held-out
two-room world, training-ray selection and the backend's fast paths."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.camera import CameraIntrinsics
from perception.geff import diagnostics, rendering, synthetic
from perception.geff.config import GeffConfig
from perception.geff.encoder import FrameTensors, grid_pixels, prepare_frame
from perception.geff.model import GeffModel
from perception.geff.train import hard_pixels, sample_training_rays, training_samples
from perception.teachers import SimulatedTeacher
from perception.text import CachedTextEncoder

DIM = 16


def _config(**kw) -> GeffConfig:  # type: ignore[no-untyped-def]
    base = dict(
        image_height=36,
        image_width=48,
        max_latents=128,
        cnn_channels=8,
        feature_dim=DIM,
        hidden=16,
        coarse_samples=24,
        fine_samples=8,
        bounded_samples=12,
        bounded_fine_samples=6,
    )
    base.update(kw)
    return GeffConfig(**base)


@pytest.fixture
def frames():  # type: ignore[no-untyped-def]
    return synthetic.orbit_sequence(
        synthetic.random_scene(5), 2, seed=5, intrinsics=CameraIntrinsics.from_hfov(64, 48, 87.0)
    )


@pytest.fixture
def teacher() -> SimulatedTeacher:
    text = CachedTextEncoder("hash", DIM, lambda texts: np.stack([synthetic.label_vector(t, DIM) for t in texts]))
    return SimulatedTeacher(text, patch_px=4, noise=0.0, blur=0.0)


def _ft(frame, teacher, config: GeffConfig) -> FrameTensors:  # type: ignore[no-untyped-def]
    return prepare_frame(frame, config, teacher.features(frame).features)


# -- bounded rays ---------------------------------------------------------------------------------


@given(x=st.floats(-0.5, 0.5), y=st.floats(-0.4, 0.4), z=st.floats(0.5, 5.0), extent=st.floats(0.01, 0.2))
@settings(max_examples=40, deadline=None)
def test_a_latent_bounds_exactly_the_pixels_of_its_splat(x: float, y: float, z: float, extent: float) -> None:
    K = torch.tensor([[40.0, 0.0, 23.5], [0.0, 40.0, 17.5], [0.0, 0.0, 1.0]])
    pos = torch.tensor([[x, y, z]])
    zmin, zmax = rendering.latent_depth_bounds(pos, torch.tensor([extent]), K, torch.eye(4), (36, 48))
    covered = zmax > 0
    np.testing.assert_allclose(zmin[covered].numpy(), z, rtol=1e-6)
    np.testing.assert_allclose(zmax[covered].numpy(), z, rtol=1e-6)
    assert bool(torch.all(torch.isinf(zmin[~covered])))
    p = pos[0]
    u, v = float(40.0 * p[0] / p[2] + 23.5), float(40.0 * p[1] / p[2] + 17.5)  # float32, as the code
    r = float(torch.clamp(torch.ceil(torch.tensor(extent) * 40.0 / p[2]), 1, 8))
    rr, cc = np.mgrid[0:36, 0:48]
    expect = (np.abs(cc - np.round(u)) <= r) & (np.abs(rr - np.round(v)) <= r)
    np.testing.assert_array_equal(covered.numpy(), expect)


def test_a_point_behind_the_camera_bounds_nothing() -> None:
    K = torch.tensor([[40.0, 0.0, 23.5], [0.0, 40.0, 17.5], [0.0, 0.0, 1.0]])
    zmin, zmax = rendering.latent_depth_bounds(
        torch.tensor([[0.0, 0.0, -1.0]]), torch.tensor([0.1]), K, torch.eye(4), (36, 48)
    )
    assert not bool((zmax > 0).any())


def test_ray_bounds_hold_the_measured_depth_almost_everywhere(frames, teacher) -> None:  # type: ignore[no-untyped-def]
    cfg = _config()
    model = GeffModel(cfg).eval()
    ft = _ft(frames[0], teacher, cfg)
    with torch.no_grad():
        cache = model.prepare(model.encode(ft))
        rows, cols = torch.nonzero(ft.depth > 0).T
        lo, hi = model.ray_bounds(cache, ft.K, ft.T_world_cam, ft.hw, rows, cols)
    d = ft.depth[rows, cols]
    inside = (lo <= d) & (d <= hi)
    assert float(inside.float().mean()) > 0.97
    assert bool(torch.all(lo >= cfg.near)) and bool(torch.all(hi <= cfg.far)) and bool(torch.all(lo < hi))
    # A ray looking away from the scene has no latents: it is unbounded.
    o, dirs = rendering.frame_rays(ft, torch.tensor([0]), torch.tensor([0]))
    T_back = ft.T_world_cam.clone()
    T_back[:3, :3] = -T_back[:3, :3]
    T_back[:3, 1] = -T_back[:3, 1]  # keep it a rotation
    lo_b, hi_b = model.ray_bounds(cache, ft.K, T_back, ft.hw, torch.tensor([17]), torch.tensor([23]))
    assert float(lo_b) == pytest.approx(cfg.near) and float(hi_b) == pytest.approx(cfg.far)


@given(u0=st.floats(10.0, 30.0), du=st.floats(1.0, 6.0), dv=st.floats(-2.0, 2.0))
@settings(max_examples=30, deadline=None)
def test_each_pixel_takes_the_depth_of_the_latent_nearest_in_the_image(u0: float, du: float, dv: float) -> None:
    K = torch.tensor([[40.0, 0.0, 23.5], [0.0, 40.0, 17.5], [0.0, 0.0, 1.0]])
    z = torch.tensor([1.0, 3.0])
    uv = torch.tensor([[u0, 17.0], [u0 + du, 17.0 + dv]])
    pos = torch.stack([(uv[:, 0] - 23.5) * z / 40.0, (uv[:, 1] - 17.5) * z / 40.0, z], dim=1)
    near = rendering.nearest_latent_depth(pos, torch.tensor([0.2, 0.6]), K, torch.eye(4), (36, 48))
    zmin, zmax = rendering.latent_depth_bounds(pos, torch.tensor([0.2, 0.6]), K, torch.eye(4), (36, 48))
    covered = zmax > 0
    assert bool(torch.equal(torch.isfinite(near), covered))
    rr, cc = np.mgrid[0:36, 0:48]
    p = uv.numpy().astype(np.float32)
    d0 = np.hypot(cc - p[0, 0], rr - p[0, 1])
    d1 = np.hypot(cc - p[1, 0], rr - p[1, 1])
    both = covered.numpy() & (zmin < zmax).numpy()  # pixels both splats cover
    clear = both & (np.abs(d0 - d1) > 1e-3)
    expect = np.where(d0 < d1, 1.0, 3.0)
    np.testing.assert_allclose(near.numpy()[clear], expect[clear], rtol=1e-6)


def test_hard_silhouettes_sample_one_side_of_a_depth_jump_only(frames, teacher) -> None:  # type: ignore[no-untyped-def]
    """Where the covering patches span a jump, a ray samples around the depth of the latent nearest
    its pixel; elsewhere the range is the soft one."""
    cfg = _config()
    model = GeffModel(cfg).eval()
    ft = _ft(frames[0], teacher, cfg)
    with torch.no_grad():
        cache = model.prepare(model.encode(ft))
        rows, cols = torch.nonzero(ft.depth > 0).T
        soft = model.ray_bounds(cache, ft.K, ft.T_world_cam, ft.hw, rows, cols)
        hard = model.ray_bounds(cache, ft.K, ft.T_world_cam, ft.hw, rows, cols, hard_silhouettes=True)
        extent = cache.geo_radius + cache.geo_shift.norm(dim=-1)
        near = rendering.nearest_latent_depth(cache.cloud.positions, extent, ft.K, ft.T_world_cam, ft.hw)[rows, cols]
    changed = (hard[0] != soft[0]) | (hard[1] != soft[1])
    assert 0 < int(changed.sum()) < len(rows)  # the scene has edges, and most pixels are not on one
    margin = cfg.bound_margin + 0.02 * near[changed]
    assert bool(torch.all(hard[0][changed] >= near[changed] - margin - 1e-5))
    assert bool(torch.all(hard[1][changed] <= near[changed] + margin + 1e-5))
    assert (
        bool(torch.all(hard[0] >= soft[0]))
        and bool(torch.all(hard[1] <= soft[1]))
        and bool(torch.all(hard[0] < hard[1]))
    )


@pytest.mark.parametrize("proposal", [True, False])
def test_bounded_rendering_stays_inside_the_bounds(frames, teacher, proposal: bool) -> None:  # type: ignore[no-untyped-def]
    cfg = _config(proposal=proposal)
    model = GeffModel(cfg).eval()
    ft = _ft(frames[0], teacher, cfg)
    rows, cols = torch.nonzero(ft.depth > 0)[::7].T
    with torch.no_grad():
        cache = model.prepare(model.encode(ft))
        o, d = rendering.frame_rays(ft, rows, cols)
        lo, hi = model.ray_bounds(cache, ft.K, ft.T_world_cam, ft.hw, rows, cols)
        out = model.render_inference(cache, o, d, bounds=(lo, hi), chunk=64)
    assert out.depth.shape == rows.shape and bool(torch.isfinite(out.depth).all())
    assert bool(torch.all(out.depth >= lo - 1e-4)) and bool(torch.all(out.depth <= hi + 1e-4))
    assert out.t.shape[1] == (cfg.bounded_fine_samples if proposal else cfg.bounded_samples + cfg.bounded_fine_samples)


def test_leftover_opacity_goes_to_the_background_given_per_ray() -> None:
    t = torch.linspace(0.5, 2.0, 16).expand(2, 16)
    w = rendering.composite_weights(rendering.neus_alpha(torch.full_like(t, 3.0), torch.tensor(300.0)))
    depth = rendering.render_depth(w, t, torch.tensor([2.0, 3.5]))
    np.testing.assert_allclose(depth.numpy(), [2.0, 3.5], atol=1e-3)


# -- the edge cut and legacy checkpoints -----------------------------------------------------------


def test_the_edge_cut_starts_without_effect(frames, teacher) -> None:  # type: ignore[no-untyped-def]
    torch.manual_seed(0)
    with_cut = GeffModel(_config(edge_cut=True)).eval()
    without = GeffModel(_config(edge_cut=False)).eval()
    state = {k: v for k, v in with_cut.state_dict().items() if not k.startswith("geometry.cut")}
    without.load_state_dict(state)
    ft = _ft(frames[0], teacher, with_cut.config)
    with torch.no_grad():
        cloud = with_cut.encode(ft)
        x = cloud.positions[::3] + 0.03 * torch.randn(len(cloud.positions[::3]), 3)
        a = with_cut.sdf(with_cut.prepare(cloud), x)
        b = without.sdf(without.prepare(cloud), x)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=0)


def test_configs_without_the_new_keys_read_as_the_first_model() -> None:
    old = _config().to_dict()
    for key in ("edge_cut", "proposal", "radius_floor", "bounded_samples", "bounded_fine_samples", "bound_margin"):
        old.pop(key)
    cfg = GeffConfig.from_dict(old)
    assert cfg.edge_cut is False and cfg.proposal is False and cfg.radius_floor == 0.75
    assert (cfg.bounded_samples, cfg.bounded_fine_samples) == (16, 8)  # as rendered before round 3
    assert (GeffConfig().bounded_samples, GeffConfig().bounded_fine_samples) == (8, 6)
    assert GeffConfig().edge_cut is True and GeffConfig().proposal is True
    assert "edge_cut" in " ".join(cfg.architecture_mismatch(GeffConfig()))
    with pytest.raises(ValueError, match="radius_floor"):
        GeffConfig(radius_floor=0.0)


# -- diagnostics ------------------------------------------------------------------------------------


def _step_view() -> FrameTensors:
    """A wall at 3 m with a box face at 1 m over the left half of the image (36 x 48)."""
    depth = torch.full((36, 48), 3.0)
    depth[:, :24] = 1.0
    K = torch.tensor([[40.0, 0.0, 23.5], [0.0, 40.0, 17.5], [0.0, 0.0, 1.0]])
    return FrameTensors(torch.zeros(3, 36, 48), depth, None, K, torch.eye(4))


def test_large_errors_are_put_down_to_their_cause() -> None:
    ft = _step_view()
    ctx = diagnostics.ray_context(ft, 128)
    ref = ft.depth.numpy()
    rows = np.array([18, 18, 18, 1, 18])
    cols = np.array([25, 22, 36, 36, 36])
    pred = np.array([1.0, 3.0, 8.0, 2.0, 3.01])  # dilation, hole at the edge, escaped, border, fine
    acc = np.array([1.0, 1.0, 0.1, 1.0, 1.0])
    cause, overlap = diagnostics.classify(pred, ref[rows, cols], acc, rows, cols, ctx)
    names = [diagnostics.CAUSES[c] if c >= 0 else "small" for c in cause]
    assert names == ["silhouette_front", "silhouette_behind", "escaped", "border", "small"]
    assert bool(overlap["front"][0]) and bool(overlap["front"][3]) and not overlap["front"][4]
    summary = diagnostics.summarise([cause], [overlap], [pred - ref[rows, cols]])
    assert summary["large_fraction"] == pytest.approx(0.8)
    assert sum(summary["exclusive"].values()) == pytest.approx(0.8)
    assert summary["squared_error_share"]["escaped"] == pytest.approx(25.0 / (4 + 4 + 25 + 1 + 1e-4), abs=1e-3)


# -- training rays ------------------------------------------------------------------------------------


def test_hard_rays_come_from_the_edges_in_the_share_asked_for() -> None:
    ft = _step_view()
    hard = hard_pixels(ft, 128)
    assert bool(hard[18, 23]) and bool(hard[0, 36]) and not bool(hard[18, 36])
    gen = torch.Generator().manual_seed(0)
    rows, cols = sample_training_rays(ft, 400, gen, hard, 0.5)
    share = float(hard[rows, cols].float().mean())
    base = float(hard.float().mean())
    assert share == pytest.approx(0.5 + 0.5 * base, abs=0.08)


def test_bounded_training_samples_cover_the_surface_band_and_end_at_the_bound() -> None:
    cfg = _config()
    depth = torch.tensor([1.0, 2.5, 4.0])
    lo, hi = torch.tensor([0.9, 2.45, 1.0]), torch.tensor([1.2, 2.6, 4.5])
    t, background = training_samples(
        depth, cfg, torch.Generator().manual_seed(1), n_uniform=10, n_surface=12, bounds=(lo, hi)
    )
    assert t.shape == (3, 2 + 10 + 12) and bool(torch.all(t[:, 1:] >= t[:, :-1]))
    assert bool(torch.all(t >= cfg.near)) and bool(torch.all(t <= background[:, None] + 1e-6))
    np.testing.assert_allclose(background.numpy(), [1.2, 2.6, 4.5])
    assert bool(torch.all(((t > depth[:, None] - 0.1) & (t < depth[:, None] + 0.1)).sum(1) >= 6))


# -- fast paths -------------------------------------------------------------------------------------


def test_teacher_features_at_latent_pixels_only_match_the_full_resize(frames, teacher) -> None:  # type: ignore[no-untyped-def]
    cfg = _config()
    feats = teacher.features(frames[0]).features
    full = prepare_frame(frames[0], cfg, feats)
    sparse = prepare_frame(frames[0], cfg, feats, latent_pixels_only=True)
    r, c = grid_pixels(full.hw, cfg.max_latents)
    assert sparse.features is None and sparse.grid_features is not None
    torch.testing.assert_close(sparse.grid_features, full.features[:, r, c].T, atol=1e-4, rtol=0)
    model = GeffModel(cfg).eval()
    with torch.no_grad():
        torch.testing.assert_close(model.encode(sparse).latents, model.encode(full).latents, atol=1e-4, rtol=0)
        with pytest.raises(ValueError, match="unjittered"):  # a jittered grid reads other pixels
            model.encode(sparse, jitter=torch.Generator().manual_seed(0))


def test_the_closed_form_prior_gradient_is_autograds(frames, teacher) -> None:  # type: ignore[no-untyped-def]
    """`GeometryDecoder.prior_and_grad` (the backend's Newton steps) gives `prior` and the gradient
    autograd takes through it, near and away from the surfaces, with and without the edge cut."""
    for edge_cut in (True, False):
        model = GeffModel(_config(edge_cut=edge_cut)).eval()
        with torch.no_grad():  # patches of varied shape, as after training
            for p in (model.geometry.normal, model.geometry.radius, model.geometry.shift):
                p.weight.normal_(0.0, 0.3)
            if model.geometry.cut is not None:
                model.geometry.cut.weight.normal_(0.0, 0.3)
                model.geometry.cut.bias[3] = 0.0
            cache = model.prepare(model.encode(_ft(frames[0], teacher, _config(edge_cut=edge_cut))))
        gen = torch.Generator().manual_seed(0)
        x = cache.cloud.positions.repeat_interleave(4, 0)
        x = x + cache.cloud.footprint.repeat_interleave(4)[:, None] * torch.randn(x.shape, generator=gen)
        idx = cache.index.query(x)
        xg = x.clone().requires_grad_(True)
        prior = model.geometry.prior(cache, xg, idx)
        (grad,) = torch.autograd.grad(prior.sum(), xg)
        with torch.no_grad():
            fast, fast_grad = model.geometry.prior_and_grad(cache, x, idx)
        torch.testing.assert_close(fast, prior.detach(), atol=1e-5, rtol=0)
        torch.testing.assert_close(fast_grad, grad, atol=1e-4, rtol=1e-4)


def test_incremental_backend_parts_match_a_fresh_prepare(frames, teacher) -> None:  # type: ignore[no-untyped-def]
    from perception.geff.backend import GeffBackend, GeffBackendConfig

    model = GeffModel(_config()).eval()
    backend = GeffBackend(GeffBackendConfig(), DIM, model=model)
    for f in frames:
        backend.integrate(f, teacher.features(f))
    assert len(backend.point_map().points) > 0
    with torch.no_grad():
        fresh = model.prepare_parts(backend.cloud)
    for key, value in fresh.items():
        kept = backend._parts[key]  # the cache the backend kept across frames
        if value is None:
            assert kept is None
        else:
            torch.testing.assert_close(kept, value, atol=1e-5, rtol=0)


# -- the second held-out world type ---------------------------------------------------------------------


def test_the_two_room_world_is_a_type_no_training_world_has() -> None:
    from sim.camera_walks import world_names
    from sim.catalog import load_world, tworoom_world

    a, b = tworoom_world(3), tworoom_world(3)
    assert a == b and tworoom_world(4) != a
    partitions = [w for w in a.walls if w.doorways]
    assert len(a.walls) == 5 and len(partitions) == 1 and partitions[0].start[1] == partitions[0].end[1] > 0
    heights = [r.size[2] for r in a.receptacles]
    assert any(h < 0.5 for h in heights) and any(h > 1.0 for h in heights)
    trained = [r.size[2] for name in world_names("builtin+4") for r in load_world(name).receptacles]
    assert all(0.5 <= h <= 0.95 for h in trained if h > 0)
    assert all(h < min(trained) or h > max(trained) for h in heights)


# -- device plumbing ----------------------------------------------------------------------------------


def test_train_runs_on_an_explicit_cpu_device_and_refuses_an_absent_one(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from executive.cli import main as geff

    args = [
        "perception",
        "train",
        "--out",
        str(tmp_path / "c.pt"),
        "--data",
        "synthetic",
        "--sequences",
        "1",
        "--frames",
        "3",
        "--rays",
        "16",
        "--quiet",
        "--max-latents",
        "48",
        "--steps",
        "1",
    ]
    assert geff(args + ["--device", "cpu"]) == 0
    assert '"device": "cpu"' in capsys.readouterr().out
    if not torch.cuda.is_available():
        assert geff(args + ["--device", "cuda"]) == 2
        assert "--device cuda: not usable here" in capsys.readouterr().err
    assert geff(args + ["--device", "cpu", "--hard-fraction", "1.5"]) == 2


# -- the benchmark's figures --------------------------------------------------------------------------


def test_evaluate_views_reports_table3_with_the_large_error_fraction_and_its_causes(frames, teacher) -> None:  # type: ignore[no-untyped-def]
    from perception.geff.bench import evaluate_views

    model = GeffModel(_config()).eval()
    labels = sorted({lab[0] for f in frames for lab in f.segmentation.labels.values()})
    vectors = dict(zip(labels, teacher.text.encode(labels)))
    with torch.no_grad():
        out = evaluate_views(frames[:1], {"geff": model}, teacher, vectors, pixels=150)
    for name in ("geff", "nearest", "bilinear"):
        assert out[f"depth_l2_{name}"] >= out[f"depth_mae_{name}"] >= 0
        assert 0.0 <= out[f"depth_large_error_fraction_{name}"] <= 1.0
    breakdown = out["depth_error_breakdown_geff"]
    assert breakdown["large_fraction"] == pytest.approx(out["depth_large_error_fraction_geff"], abs=1e-4)
    assert sum(breakdown[c] for c in diagnostics.CAUSES) == pytest.approx(breakdown["large_fraction"], abs=1e-4)
    assert out["depth_l2_ratio_geff_to_bilinear"] == pytest.approx(
        out["depth_l2_geff"] / out["depth_l2_bilinear"], rel=0.01
    )
    assert -1.0 <= out["feature_cosine_geff"] <= 1.0


def test_a_frame_after_its_predecessor_was_carved_away_is_still_decoded(teacher) -> None:  # type: ignore[no-untyped-def]
    """The scene latent renumbers new latents after its newest survivor; the backend must follow
    that numbering (it kept its own counter, and after the newest latents were carved the next
    frames' points were checked against the wrong ids and not decoded)."""
    from perception.geff.backend import GeffBackend, GeffBackendConfig

    views = synthetic.orbit_sequence(
        synthetic.random_scene(6), 3, seed=6, intrinsics=CameraIntrinsics.from_hfov(64, 48, 87.0)
    )
    backend = GeffBackend(GeffBackendConfig(carve=False), DIM, model=GeffModel(_config()).eval())
    backend.integrate(views[0], teacher.features(views[0]))
    first = int(backend.cloud.order.max())
    backend.integrate(views[1], teacher.features(views[1]))
    backend._drop((backend.cloud.order > first).cpu().numpy())  # as if the next view saw through all of them
    before = len(backend.point_map().points)
    backend.integrate(views[2], teacher.features(views[2]))
    owners = backend._owner
    assert len(backend.point_map().points) > before
    assert np.isin(owners, backend.cloud.order.cpu().numpy()).all()
    newest = backend.cloud.order > first
    assert np.isin(backend.cloud.order[newest].cpu().numpy(), owners).mean() > 0.5
