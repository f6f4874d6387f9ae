"""The `geff` backend behind the perception service: protocol, decoded map, config errors."""

from __future__ import annotations

import numpy as np
import pytest

from perception.config import PerceptionConfig
from perception.geff.backend import GeffBackend, GeffBackendConfig, make_backend
from perception.geff.checkpoint import save_checkpoint
from perception.geff.model import GeffModel
from perception.service import MapPerceptionService
from perception.types import PerceptionError, PerceptionService


@pytest.fixture
def service(small_config, hash_text, teacher, tmp_path):  # type: ignore[no-untyped-def]
    ckpt = save_checkpoint(tmp_path / "g.pt", GeffModel(small_config))
    backend = make_backend({"checkpoint": str(ckpt), "device": "cpu"}, dim=hash_text.dim)
    return MapPerceptionService(backend, hash_text, teacher, PerceptionConfig(backend="geff"))


def test_the_service_over_geff_satisfies_the_perception_protocol(service, frames, scene) -> None:  # type: ignore[no-untyped-def]
    for name in ("integrate", "query", "locate", "query_part", "grid", "distance", "reset"):
        assert callable(getattr(service, name)) and hasattr(PerceptionService, name)
    import torch

    service.integrate(frames[0])
    pm = service.backend.point_map()
    assert len(pm) > 100 and pm.features.shape == (len(pm), service.text.dim)
    # The map is decoded from the latents: its points sit on the field's zero level set, and
    # (even untrained, through the surface-patch prior) within a latent footprint of the surfaces.
    cache = service.backend.model.prepare(service.backend.cloud)
    with torch.no_grad():
        s = service.backend.model.sdf(cache, torch.as_tensor(np.asarray(pm.points, dtype=np.float32)))
    assert float(s.abs().max()) < GeffBackendConfig().surface_tol
    assert np.median(np.abs(scene.sdf(np.asarray(pm.points, dtype=np.float64)))) < 0.2
    for f in frames[1:3]:
        service.integrate(f)
    pm = service.backend.point_map()
    q = service.query(["crate"], ["wall"])
    assert q.points.shape == (len(pm), 3) and q.scores.shape == (len(pm),)
    assert np.all((q.scores >= 0) & (q.scores <= 1))
    grid = service.grid()
    assert grid.occupancy.shape == grid.known.shape and grid.known.any()
    assert service.distance(np.asarray(pm.points[:5], dtype=np.float64)).max() < 1e-6
    assert isinstance(service.locate("crate"), list)
    service.reset()
    assert len(service.backend.point_map()) == 0


def test_latent_memory_is_bounded_by_merging(small_config, hash_text, teacher, frames, tmp_path) -> None:  # type: ignore[no-untyped-def]
    backend = GeffBackend(GeffBackendConfig(merge_voxel=0.5, device="cpu"), hash_text.dim, GeffModel(small_config))
    for i in range(3):
        f = frames[0]
        backend.integrate(f, teacher.features(f))
    coarse = len(backend.cloud)
    assert coarse <= small_config.max_latents
    v0 = backend.point_map().version
    backend.integrate(frames[1], teacher.features(frames[1]))
    assert backend.point_map().version > v0


def test_latents_seen_through_by_a_new_view_are_carved(small_config, hash_text, teacher, frames) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import replace

    backend = GeffBackend(GeffBackendConfig(device="cpu", merge_voxel=0.0), hash_text.dim, GeffModel(small_config))
    near = replace(frames[0], depth=np.where(frames[0].depth > 0, frames[0].depth * 0.5, 0).astype(np.float32))
    backend.integrate(near, teacher.features(near))  # a "thing" at half the depth ...
    n_before = len(backend.cloud)
    backend.integrate(frames[0], teacher.features(frames[0]))  # ... is gone: the view sees past it
    assert len(backend.cloud) < 1.2 * n_before
    assert backend.cloud.order.min() >= n_before * 0.5


def test_bad_config_and_mismatched_checkpoints_are_clear_errors(small_config, tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(PerceptionError, match="perception.geff: unknown key"):
        make_backend({"voxels": 1}, dim=32)
    with pytest.raises(PerceptionError, match="perception.geff.checkpoint: .*no such checkpoint"):
        make_backend({"checkpoint": str(tmp_path / "missing.pt")}, dim=32)
    ckpt = save_checkpoint(tmp_path / "g.pt", GeffModel(small_config))
    with pytest.raises(PerceptionError, match="decodes 32-d features but the text encoder embeds into 384-d"):
        make_backend({"checkpoint": str(ckpt)}, dim=384)


def test_backend_geff_works_out_of_the_box_with_the_shipped_checkpoint(scene) -> None:  # type: ignore[no-untyped-def]
    """`perception: {backend: geff}`: shipped model, MiniLM text, simulated teacher; an object in an
    unseen analytic room is found where it is (geometry and semantics decoded from latents)."""
    from drivers.camera import CameraIntrinsics
    from perception.geff import synthetic
    from perception.service import make_perception

    service = make_perception({"backend": "geff", "geff": {"device": "cpu"}})
    frames = synthetic.orbit_sequence(scene, 3, seed=3, intrinsics=CameraIntrinsics.from_hfov(160, 120, 87.0))
    for f in frames:
        service.integrate(f)
    seen = {int(i) for f in frames for i in np.unique(f.segmentation.ids)}
    boxes = [b for k, b in enumerate(scene.boxes) if k + 3 in seen]
    assert boxes, "the orbit should see at least one box"
    target = max(boxes, key=lambda b: np.prod(b.half))
    clusters = service.locate(target.label[0])
    assert clusters, f"nothing found for {target.label[0]!r}"
    best = min(clusters[:3], key=lambda c: np.linalg.norm(c.centroid - np.asarray(target.centre)))
    assert np.linalg.norm(best.centroid[:2] - np.asarray(target.centre[:2])) < 0.4
