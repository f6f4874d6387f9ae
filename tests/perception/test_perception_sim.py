"""The projection service on the MuJoCo worlds, with frames from the simulated head and wrist
cameras (ray-cast depth and segmentation, seeded depth noise)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")


def _receptacle_center(scanner, name):  # type: ignore[no-untyped-def]
    return scanner.object_center(name)


@pytest.mark.parametrize(
    "text,instance", [("kitchen counter", "kitchen_counter"), ("kitchen island", "kitchen_island")]
)
def test_locate_receptacle_within_30_cm(sim_kitchen, text, instance):
    scanner, svc = sim_kitchen
    best = svc.locate(text)[0]
    truth = _receptacle_center(scanner, instance)
    # Navigation goals are planar: compare in the floor plane.
    assert np.linalg.norm(best.centroid[:2] - truth[:2]) < 0.3


def test_locate_object_on_the_receptacle_within_10_cm(sim_kitchen):
    scanner, svc = sim_kitchen
    counter = svc.locate("kitchen counter")[0]
    # search_object: the best "cup" cluster on the located counter.
    on_counter = [
        c
        for c in svc.locate("cup")
        if np.all(c.centroid[:2] >= counter.lower[:2] - 0.1) and np.all(c.centroid[:2] <= counter.upper[:2] + 0.1)
    ]
    assert on_counter
    assert np.linalg.norm(on_counter[0].centroid - scanner.object_center("red_mug")) < 0.1


def test_query_part_handle_within_3_cm(sim_kitchen):
    scanner, svc = sim_kitchen
    truth = scanner.object_center("red_mug")
    mug = min(svc.locate("mug"), key=lambda c: np.linalg.norm(c.centroid - truth))
    parts = svc.query_part(mug, "handle")
    assert parts
    assert np.linalg.norm(parts[0].centroid - scanner.part_center("red_mug", "handle")) < 0.03


def test_grid_of_the_kitchen_blocks_furniture_and_leaves_the_aisle_free(sim_kitchen):
    scanner, svc = sim_kitchen
    g = svc.grid()
    island = scanner.object_center("kitchen_island")
    assert np.isinf(g.cost[g.cell_of(island[0], island[1])]) or g.occupancy[g.cell_of(island[0] - 0.7, island[1])]
    free = g.cell_of(5.0, 1.5)
    assert g.known[free] and not g.occupancy[free] and np.isfinite(g.cost[free])


def test_person_walking_away_in_the_lab_leaves_the_grid(text_encoder):
    from perception_frames import SimScanner

    from perception.service import make_perception

    scanner = SimScanner("lab")
    svc = make_perception({})
    world = scanner.world
    # Step until the visitor is inside, then watch them from where the robot starts.
    world.step(12.0)  # the visitor has walked in through the door
    px, py = _person_xy(world)
    # Watch from 2 m on the room side, with the far wall behind them (through the open door the
    # camera gets no returns, and no return proves no free space).
    rx, ry, yaw = px, py - 2.0, np.pi / 2
    for k in range(4):
        svc.integrate(scanner.head_frame(rx, ry, yaw + 0.05 * k))
    g = svc.grid()
    near = _cells_near(g, px, py, 0.35)
    assert g.occupancy[near].any() and np.isinf(g.cost[near]).any()
    world.step(20.0)  # the visitor walks on
    qx, qy = _person_xy(world)
    assert np.hypot(qx - px, qy - py) > 1.0
    gone = None
    for k in range(6):
        svc.integrate(scanner.head_frame(rx, ry, yaw + 0.05 * (k % 4)))
        g = svc.grid()
        near = _cells_near(g, px, py, 0.35)
        if not g.occupancy[near].any():
            gone = k + 1
            break
    assert gone is not None and gone <= 4


def _person_xy(world):  # type: ignore[no-untyped-def]
    from sim.ground_truth import GroundTruth

    (xy,) = GroundTruth(world).people().values()
    return float(xy[0]), float(xy[1])


def _cells_near(g, x, y, radius):  # type: ignore[no-untyped-def]
    ii, jj = np.mgrid[0 : g.shape[0], 0 : g.shape[1]]
    cx, cy = g.origin_x + (jj + 0.5) * g.resolution, g.origin_y + (ii + 0.5) * g.resolution
    return np.hypot(cx - x, cy - y) < radius
