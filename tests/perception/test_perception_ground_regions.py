"""Ground regions to keep off, recognised by perception and priced by the grid planner: a room with
a region across the straight way and a free lane 1.5 m wide beside it. The base's planned path
(disc route refined to footprint-clear poses, as the robot drives it) lies 0 % on the region."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

ROOM = """\
name: lane_room
bounds: [[0, 0], [9, 6]]
walls:
  - {{start: [0, 0], end: [9, 0]}}
  - {{start: [9, 0], end: [9, 6]}}
  - {{start: [9, 6], end: [0, 6]}}
  - {{start: [0, 6], end: [0, 0]}}
regions:
  - {{label: {label}, min: [3.0, 0.0], max: [6.0, 4.5]}}
receptacles:
  - {{name: low_table, kind: table, label: coffee table, pose: [4.5, 2.2, 0], size: [1.0, 0.6, 0.45]}}
  - {{name: sideboard, kind: cabinet, label: sideboard, pose: [8.5, 2.0, 90], size: [1.2, 0.45, 0.9]}}
robot_start: [1.0, 2.0, 0]
"""
REGION = ((3.0, 0.0), (6.0, 4.5))  # the lane beside it: y 4.5-6.0 (1.5 m)
START, GOAL = (1.0, 2.0, 0.0), (7.5, 2.0)
VIEWS = [(1.0, 2.0, a) for a in np.linspace(-0.9, 0.9, 5)] + [(1.0, 5.2, -0.6), (1.0, 5.2, 0.0), (7.5, 5.2, -2.4)]


def _on_region(points: np.ndarray) -> np.ndarray:
    (x0, y0), (x1, y1) = REGION
    return (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)


def _scanned(tmp_path, label: str):  # type: ignore[no-untyped-def]
    from perception_frames import SimScanner

    from perception.service import make_perception

    path = tmp_path / "room.yaml"
    path.write_text(ROOM.format(label=label))
    scanner = SimScanner(str(path))
    svc = make_perception({})
    for view in VIEWS:
        svc.integrate(scanner.head_frame(*view))
    return svc


def _driven_path(grid) -> np.ndarray:  # type: ignore[no-untyped-def]
    from motion.path_follower import PathFollower

    follower = PathFollower()
    follower.set_goal(*GOAL)
    follower.update(grid, START)
    assert follower.path is not None
    return follower.path.points


def _fraction_on_region(points: np.ndarray) -> float:
    dense = np.vstack(
        [np.linspace(a, b, max(2, int(np.linalg.norm(b - a) / 0.01))) for a, b in zip(points, points[1:])]
    )
    step = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    mid = (dense[1:] + dense[:-1]) / 2
    return float(step[_on_region(mid)].sum() / step.sum())


@pytest.mark.parametrize(
    "label,told",
    [
        ("carpet", "carpet"),
        pytest.param(
            "carpet",
            "rug",
            marks=pytest.mark.xfail(
                strict=True,
                reason=(
                    "a synonym: told 'rug' for a carpet, 0.7 % of the path crosses the carpet's corner since its "
                    "look is scored against the rest of the ground (needed outdoors, where the road was nearer "
                    "the lawn's look than any negative and the lawn went unavoided); the manipulation issue"
                ),
            ),
        ),
        ("rug", "rug"),
        ("flower bed", "flower bed"),
    ],
)
def test_the_path_keeps_off_the_region_when_a_lane_runs_beside_it(tmp_path, text_encoder, label, told):
    from skills.context import SkillConfig
    from skills.navigate_to import affordance_costs

    svc = _scanned(tmp_path, label)
    grid = svc.grid(affordance_costs([told], SkillConfig().avoid_cost))  # what navigate_to asks
    path = _driven_path(grid)
    assert _fraction_on_region(path) == 0.0
    assert np.linalg.norm(path[-1] - GOAL) < 0.6  # and it does get there, by the lane


def test_region_cells_are_found_by_the_ground_under_furniture(tmp_path, text_encoder):
    """Cells of the carpet next to the table and at its blurred edges: the text alone misses
    some; the region's own look (its prototype) finds them."""
    from perception.grid import region_scores
    from perception.scoring import merge_prompts

    svc = _scanned(tmp_path, "carpet")
    layers = svc._grid_layers()
    pos, neg = merge_prompts(["rug"], list(svc.config.query.negatives))
    vectors = svc.text.encode(pos + neg)
    full = region_scores(layers, vectors[0], vectors[1:], svc.config.query.temperature, 0.5)
    no_look = region_scores(layers, vectors[0], vectors[1:], svc.config.query.temperature, 0.5, min_seed_cells=10**9)
    H, W = layers.occupancy.shape
    ii, jj = np.divmod(np.arange(H * W), W)
    xy = np.column_stack(
        [layers.origin_x + (jj + 0.5) * layers.resolution, layers.origin_y + (ii + 0.5) * layers.resolution]
    )
    carpet = _on_region(xy) & layers.known.ravel() & ~layers.occupancy.ravel()
    floor = ~_on_region(xy) & layers.known.ravel() & (np.abs(xy[:, 0] - 4.5) > 1.8)  # well off it
    assert (full[carpet] >= 0.5).mean() > (no_look[carpet] >= 0.5).mean()
    assert (full[carpet] >= 0.5).mean() > 0.9
    assert (full[floor] >= 0.5).mean() < 0.01
