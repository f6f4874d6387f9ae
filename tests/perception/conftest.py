"""Shared, expensive fixtures: the MiniLM encoder (loaded once) and scanned maps."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="session")
def text_encoder():
    from perception.encoders import make_text_encoder

    encoder = make_text_encoder()
    loader = getattr(encoder, "loader", None)
    if loader is not None:  # the model loads in the background: wait here, not inside a timed call
        loader.model()
    return encoder


@pytest.fixture(scope="session")
def kitchen():
    from perception.synthetic import kitchen_scene

    return kitchen_scene()


@pytest.fixture(scope="session")
def kitchen_frames(kitchen):
    from perception_frames import synthetic_scan, wrist_views

    return synthetic_scan(kitchen), wrist_views(kitchen, kitchen.center_of("mug", "handle"))


@pytest.fixture(scope="session")
def scanned(text_encoder, kitchen_frames):
    """A projection-backed service that has seen the analytic kitchen (head scan + wrist views).

    Shared by read-only tests; tests that change the map build their own service."""
    from perception.service import make_perception

    # a map as of its frames: the person seen early in the scan stays (forgetting what moves
    # once unseen has its own tests)
    svc = make_perception({"grid": {"transient": []}})
    head, wrist = kitchen_frames
    for f in head + wrist:
        svc.integrate(f)
    return svc


@pytest.fixture(scope="session")
def sim_kitchen(text_encoder):
    """(scanner, service) after a head-camera scan of the MuJoCo kitchen and wrist views of the
    red mug's handle."""
    from perception_frames import SimScanner

    from perception.service import make_perception

    scanner = SimScanner("kitchen")
    svc = make_perception({})
    for x, y in [(5.0, 2.0), (3.0, 1.5), (7.0, 2.5)]:
        for yaw in np.deg2rad([0, 60, 120, 180, 240, 300]):
            svc.integrate(scanner.head_frame(x, y, yaw))
    for x in [1.8, 2.4, 3.0, 3.6, 4.2]:  # along the counter, as navigate_to would
        svc.integrate(scanner.head_frame(x, 4.4, np.pi / 2))
    for x in [2.2, 3.8]:  # and looking back at the island
        svc.integrate(scanner.head_frame(x, 4.4, -np.pi / 2))
    handle = scanner.part_center("red_mug", "handle")
    for ang in np.linspace(-0.9, 0.9, 5):  # wrist_multiview: views from the room side
        eye = handle + 0.25 * np.array([np.cos(-np.pi / 2 + ang), np.sin(-np.pi / 2 + ang), 0.0]) + [0, 0, 0.15]
        svc.integrate(scanner.wrist_frame(eye, handle))
    return scanner, svc
