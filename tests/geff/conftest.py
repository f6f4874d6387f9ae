"""Shared fixtures for the GeFF tests: a small config, analytic scenes, a hash text encoder."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drivers.camera import CameraIntrinsics
from perception.geff import synthetic
from perception.geff.config import GeffConfig
from perception.geff.encoder import prepare_frame
from perception.teachers import SimulatedTeacher
from perception.text import CachedTextEncoder

DIM = 32


@pytest.fixture
def small_config() -> GeffConfig:
    return GeffConfig(
        image_height=36,
        image_width=48,
        max_latents=128,
        cnn_channels=16,
        feature_dim=DIM,
        hidden=32,
        coarse_samples=32,
        fine_samples=16,
    )


@pytest.fixture
def hash_text() -> CachedTextEncoder:
    """Each text gets a fixed random unit vector: exact matches only, no language model needed."""
    return CachedTextEncoder("hash", DIM, lambda texts: np.stack([synthetic.label_vector(t, DIM) for t in texts]))


@pytest.fixture
def teacher(hash_text: CachedTextEncoder) -> SimulatedTeacher:
    return SimulatedTeacher(hash_text, patch_px=4, noise=0.0, blur=0.0)


@pytest.fixture
def scene() -> synthetic.Scene:
    return synthetic.random_scene(3)


@pytest.fixture
def frames(scene: synthetic.Scene):  # type: ignore[no-untyped-def]
    return synthetic.orbit_sequence(scene, 4, seed=3, intrinsics=CameraIntrinsics.from_hfov(64, 48, 87.0))


@pytest.fixture
def tensors(frames, teacher, small_config):  # type: ignore[no-untyped-def]
    return [prepare_frame(f, small_config, teacher.features(f).features) for f in frames]


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)
