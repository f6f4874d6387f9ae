"""Receptacles of every kind and height are located from the head camera as soon as they are in
view: a living room in the world-file format (a 0.5 m coffee table, a 0.35 m bench, a 1.2 m
cabinet, a 1.8 m bookshelf), frames from the simulator's head camera at the robot's start only."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

LIVING_ROOM = """\
name: living_room
bounds: [[0, 0], [9, 7]]
walls:
  - {start: [0, 0], end: [9, 0]}
  - {start: [9, 0], end: [9, 7]}
  - {start: [9, 7], end: [0, 7]}
  - {start: [0, 7], end: [0, 0]}
regions:
  - {label: carpet, min: [4.2, 2.2], max: [6.6, 4.4]}
receptacles:
  - {name: coffee_table, kind: table, label: coffee table, pose: [5.4, 3.3, 0], size: [1.0, 0.6, 0.5]}
  - {name: bench, kind: bench, label: bench, pose: [4.2, 5.2, 0], size: [1.4, 0.4, 0.35]}
  - {name: cabinet, kind: cabinet, label: cabinet, pose: [6.4, 0.9, 0], size: [0.9, 0.45, 1.2]}
  - {name: bookshelf, kind: shelf, label: bookshelf, pose: [8.6, 3.0, 90], size: [1.4, 0.35, 1.8]}
objects:
  - {name: mug, template: mug, on: coffee_table, at: [0.2, 0.0]}
  - {name: block, template: toy_block, on: bookshelf, at: [0.0, 0.0]}
robot_start: [1.0, 3.0, 0]
"""


@pytest.fixture(scope="module")
def living_room(tmp_path_factory, text_encoder):  # type: ignore[no-untyped-def]
    from perception_frames import SimScanner

    from perception.service import make_perception

    path = tmp_path_factory.mktemp("worlds") / "living_room.yaml"
    path.write_text(LIVING_ROOM)
    scanner = SimScanner(str(path))
    svc = make_perception({})
    x, y, _ = scanner.world.spec.robot_start
    for yaw in (-0.35, 0.0, 0.35):  # the head camera at the start, turning a little: no driving
        svc.integrate(scanner.head_frame(x, y, yaw))
    return scanner, svc


@pytest.mark.parametrize("name", ["coffee_table", "bench", "cabinet", "bookshelf"])
def test_every_receptacle_in_view_is_located_from_the_start(living_room, name):  # type: ignore[no-untyped-def]
    scanner, svc = living_room
    spec = scanner.world.spec
    receptacle = spec.receptacle(name)
    distance = float(np.hypot(receptacle.pose[0] - spec.robot_start[0], receptacle.pose[1] - spec.robot_start[1]))
    assert distance > 4.0 or name == "bench"  # most lie beyond the 4 m mapping range
    clusters = svc.locate(receptacle.label)
    assert clusters, f"no cluster for {receptacle.label!r} at {distance:.1f} m"
    best = clusters[0]
    assert best.score >= 0.6  # the skills' min_cluster_score
    assert np.linalg.norm(best.centroid[:2] - np.array(receptacle.pose[:2])) < 0.5


def test_far_points_stay_out_of_the_grid(living_room):  # type: ignore[no-untyped-def]
    scanner, svc = living_room
    pm = svc.point_map()
    far = np.asarray(pm.resolution) > svc.config.grid.max_point_size
    assert far.any()  # the far level holds the bookshelf's side of the room
    g = svc.grid()
    # The bookshelf (8.6, 3.0), 7.6 m away, is seen only at the far level: not an obstacle yet.
    i, j = g.cell_of(8.6, 3.0)
    inside = 0 <= i < g.shape[0] and 0 <= j < g.shape[1]
    assert not inside or not g.occupancy[i, j]
