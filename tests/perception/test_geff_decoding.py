"""The geff backend's decoded map is what the first fast version decoded (issue 17 speed work).

The backend's integrate was sped up (closed-form prior gradient, fused decoder ops, a sparse
teacher-feature sum, shared neighbour offsets) without changing what it returns. The reference
file holds the map the implementation at commit a13ebd4 decoded from two frames of an analytic
room with the shipped checkpoint; regenerate it (after retraining the shipped model, or on
purpose) by running this file with that commit's code on the path:

    PYTHONPATH=/path/to/old/tree python tests/perception/test_geff_decoding.py OUT.npz
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).with_name("data") / "geff_decoded_map_reference.npz"
PROJECTIONS = 4  # fixed random unit directions the 384-d features are compared along
# Tolerances: float rounding differs between the two implementations (and between CPUs), so
# points are matched by position, not by index, and a few seeds near the surface test may flip.
POINT_TOL_M = 1e-4
MATCHED_SHARE = 0.995
FEATURE_TOL = 1e-4  # |projection difference| / feature norm; measured: 4e-6 at the 99.5th percentile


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


def test_the_decoded_map_matches_the_reference_implementation() -> None:
    from scipy.spatial import cKDTree

    ref = np.load(REFERENCE)
    points, proj, norm = decoded_map()
    assert abs(len(points) - len(ref["points"])) <= 0.005 * len(ref["points"]), (len(points), len(ref["points"]))
    dist, match = cKDTree(points).query(ref["points"])
    close = dist < POINT_TOL_M
    assert close.mean() >= MATCHED_SHARE, f"only {close.mean():.4f} of the reference points decoded again"
    err = np.abs(proj[match[close]] - ref["projections"][close]).max(1) / np.maximum(norm[match[close]], 1e-9)
    assert np.quantile(err, MATCHED_SHARE) < FEATURE_TOL, np.quantile(err, [0.5, 0.99, 1.0])


if __name__ == "__main__":
    pts, projections, _ = decoded_map()
    np.savez_compressed(sys.argv[1], points=pts, projections=projections)
    print(f"{len(pts)} points -> {sys.argv[1]}")
