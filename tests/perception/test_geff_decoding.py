"""The geff backend's decoded map against the exact decode (issue 17 speed work).

Round 2 sped up the backend's integrate (closed-form prior gradient, fused decoder ops, a sparse
teacher-feature sum, shared neighbour offsets) without changing what it returns. The reference
file holds the map that exact implementation (commit a13ebd4) decoded from two frames of an
analytic room with the shipped checkpoint. Round 3's decode (`project_to_surface` with `tol`:
the full g_geo evaluated once per seed instead of twice, a last Newton step on that value left
unevaluated, seeds the test fails evaluated again) moves points along the surface's normal by
about the exact decode's own distance to the zero level set (median ~1 mm, 90th percentile
~8 mm on the held-out views), so the specification is stated in those terms. Regenerate the
reference (after retraining the shipped model, or on purpose) by running this file with that
commit's code on the path:

    PYTHONPATH=/path/to/old/tree python tests/perception/test_geff_decoding.py OUT.npz
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

REFERENCE = Path(__file__).with_name("data") / "geff_decoded_map_reference.npz"
PROJECTIONS = 4  # fixed random unit directions the 384-d features are compared along
# Measured on this scene at round 3 (in brackets), with room for float rounding across CPUs:
COUNT_TOL = 0.01  # relative difference in point count (+0.32 %)
NEAR_M, NEAR_SHARE = 0.01, 0.94  # reference points with a decoded point within 1 cm (95.7 %)
FAR_M, FAR_SHARE = 0.03, 0.99  # ... within 3 cm, and decoded points within 3 cm of the reference (99.5 / 99.4 %)
SAME_M, SAME_SHARE = 1e-3, 0.70  # ... within 1 mm: the seeds whose path did not change (74.9 %)
FEATURE_TOL = 5e-3  # |projection difference| / feature norm at points matched within 1 mm, 99th percentile (1.6e-3)


def decoded_map() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (P, 3) m, feature projections (P, PROJECTIONS) and feature norms (P,) of the map the shipped checkpoint
    decodes from two frames of `synthetic.random_scene(3)` at 160 x 120 (hash text, 384-d)."""
    from drivers.camera import CameraIntrinsics
    from perception.geff import synthetic
    from perception.geff.backend import GeffBackend, GeffBackendConfig
    from perception.teachers import SimulatedTeacher
    from perception.text import CachedTextEncoder

    dim = 384
    text = CachedTextEncoder("hash", dim, lambda texts: np.stack([synthetic.label_vector(t, dim) for t in texts]))
    teacher = SimulatedTeacher(text, patch_px=8, noise=0.0, blur=0.0)
    frames = synthetic.orbit_sequence(
        synthetic.random_scene(3), 2, seed=3, intrinsics=CameraIntrinsics.from_hfov(160, 120, 87.0)
    )
    backend = GeffBackend(GeffBackendConfig(device="cpu"), dim)
    for f in frames:
        backend.integrate(f, teacher.features(f))
    pm = backend.point_map()
    dirs = np.random.default_rng(0).normal(size=(dim, PROJECTIONS))
    dirs /= np.linalg.norm(dirs, axis=0)
    feats = np.asarray(pm.features, dtype=np.float64)
    return np.asarray(pm.points, dtype=np.float32), (feats @ dirs).astype(np.float32), np.linalg.norm(feats, axis=1)


def test_the_decoded_map_matches_the_exact_decode_within_its_convergence() -> None:
    from scipy.spatial import cKDTree

    ref = np.load(REFERENCE)
    points, proj, norm = decoded_map()
    assert abs(len(points) - len(ref["points"])) <= COUNT_TOL * len(ref["points"]), (len(points), len(ref["points"]))
    dist, match = cKDTree(points).query(ref["points"])
    back, _ = cKDTree(ref["points"]).query(points)
    assert np.mean(dist < NEAR_M) >= NEAR_SHARE, np.mean(dist < NEAR_M)
    assert np.mean(dist < FAR_M) >= FAR_SHARE and np.mean(back < FAR_M) >= FAR_SHARE, (
        np.mean(dist < FAR_M),
        np.mean(back < FAR_M),
    )
    same = dist < SAME_M
    assert same.mean() >= SAME_SHARE, same.mean()
    err = np.abs(proj[match[same]] - ref["projections"][same]).max(1) / np.maximum(norm[match[same]], 1e-9)
    assert np.quantile(err, 0.99) < FEATURE_TOL, np.quantile(err, [0.5, 0.99, 1.0])


def test_the_fast_projection_lands_as_close_to_the_surface_as_the_exact_one() -> None:
    """`project_to_surface` with tol (the backend's) against the exact path on the same seeds:
    about as many seeds accepted, and the accepted points about as close to g_geo's zero level
    set (|s| with fresh neighbours); only the unevaluated last step can leave a few beyond tol."""
    from drivers.camera import CameraIntrinsics
    from perception.geff import synthetic
    from perception.geff.backend import DEFAULT_CHECKPOINT, project_to_surface, tangent_seeds
    from perception.geff.checkpoint import load_checkpoint
    from perception.geff.encoder import prepare_frame
    from perception.teachers import SimulatedTeacher
    from perception.text import CachedTextEncoder

    dim, tol = 384, 0.02
    text = CachedTextEncoder("hash", dim, lambda texts: np.stack([synthetic.label_vector(t, dim) for t in texts]))
    teacher = SimulatedTeacher(text, patch_px=8, noise=0.0, blur=0.0)
    (frame,) = synthetic.orbit_sequence(
        synthetic.random_scene(5), 1, seed=5, intrinsics=CameraIntrinsics.from_hfov(160, 120, 87.0)
    )
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    model.eval()
    with torch.no_grad():
        cloud = model.encode(prepare_frame(frame, model.config, teacher.features(frame).features))
        cache = model.prepare(cloud)
        normal = torch.einsum("nij,nj->ni", cloud.rotations, cache.geo_normal)
        seeds = tangent_seeds(cloud.positions, normal, cloud.footprint).reshape(-1, 3)
        step = cloud.footprint.repeat_interleave(9)
        residual = {}
        for name, fast_tol in (("exact", None), ("fast", tol)):
            x, err, idx, rel = project_to_surface(model, cache, seeds, step, use_prior=True, tol=fast_tol)
            ok = err < tol
            torch.testing.assert_close(rel, _offsets(cache, idx, x))  # g_sem's inputs are at the returned points
            residual[name] = model.geometry(cache, x[ok], cache.index.query(x[ok])).abs().numpy()
    exact, fast = residual["exact"], residual["fast"]
    assert abs(len(fast) - len(exact)) <= 0.02 * len(exact), (len(fast), len(exact))
    assert np.median(fast) <= 1.25 * np.median(exact), (np.median(fast), np.median(exact))
    assert np.quantile(fast, 0.9) <= 1.25 * np.quantile(exact, 0.9)
    assert exact.max() < tol and np.mean(fast < tol) >= 0.99, np.mean(fast < tol)


def _offsets(cache, idx, x):  # type: ignore[no-untyped-def]
    from perception.geff.decoders import relative_offsets

    return relative_offsets(cache.cloud, idx, x)


if __name__ == "__main__":
    pts, projections, _ = decoded_map()
    np.savez_compressed(sys.argv[1], points=pts, projections=projections)
    print(f"{len(pts)} points -> {sys.argv[1]}")
