"""The run's pictures: tree.dot (every node its own, names quoted), tree.svg (statuses as fills,
full labels), map.png (a legend entry for every colour, impassable cells apart from the scores,
avoided regions and viewpoints drawn)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import py_trees
import pydot
from py_trees.common import Status

from executive.missions.loader import parse_mission
from executive.reports.run_map import AVOIDED_ALPHA, COLOURS, MapLayers, Viewpoint, _blend, draw_layers, viewpoints_from
from executive.reports.tree_picture import STATUS_FILL, draw_tree_svg
from executive.reports.tree_picture import tree_to_dot as status_dot
from executive.run.tree import build_tree, display_context, tree_to_dot
from perception.types import Cluster, SemanticGrid

MISSION = """\
name: pictures
steps:
  - explore: {until: table}
  - navigate_to: {target: table, avoid: lawn}
  - search_object: {object: mug, within: table}
  - grasp:
"""


def _tree():  # type: ignore[no-untyped-def]
    return build_tree(parse_mission(MISSION, "m.yaml"), display_context())


def test_dot_has_one_node_per_behaviour_even_with_colons_in_names() -> None:
    tree = _tree()
    names = [n.name for n in tree.root.iterate()]
    assert "explore:LookLeft" in names and "explore:LookRight" in names
    (graph,) = pydot.graph_from_dot_data(tree_to_dot(tree.root))
    nodes = [n for n in graph.get_nodes() if n.get_name() not in ("node", "edge", "graph")]
    assert len(nodes) == len(names)
    labels = [n.get("label").strip('"').split(" ", 1)[-1].replace("\\n", " ") for n in nodes]
    for name in ("explore:LookLeft", "explore:LookRight"):
        assert sum(label == name for label in labels) == 1, labels
    assert len(graph.get_edges()) == len(names) - 1


def test_dot_quotes_quotes_and_backslashes_in_names() -> None:
    root = py_trees.composites.Sequence(
        'say "hi" \\ now: x', memory=True, children=[py_trees.behaviours.Success("a:b")]
    )
    (graph,) = pydot.graph_from_dot_data(tree_to_dot(root))
    assert len([n for n in graph.get_nodes() if re.fullmatch(r"n\d+", n.get_name())]) == 2


def test_the_status_dot_fills_each_node_by_its_status() -> None:
    root = py_trees.composites.Sequence(
        "root",
        memory=True,
        children=[
            py_trees.behaviours.Success("ok"),
            py_trees.behaviours.Failure("bad"),
            py_trees.behaviours.Success("never"),
        ],
    )
    root.tick_once()
    text = status_dot(root)
    fills = dict(re.findall(r'label="([^"]+)", shape=\w+, fillcolor="(#[0-9a-f]+)"', text))
    assert fills["ok"] == STATUS_FILL[Status.SUCCESS][0]
    assert fills["bad"] == STATUS_FILL[Status.FAILURE][0]
    assert fills["never"] == STATUS_FILL[Status.INVALID][0]


def test_the_tree_svg_shows_statuses_as_fills_and_never_cuts_a_label(tmp_path: Path) -> None:
    long_name = "ThisIsAVeryLongBehaviourNameThatUsedToBeCut:WithASuffix"
    root = py_trees.composites.Sequence(
        "root", memory=True, children=[py_trees.behaviours.Success("ok"), py_trees.behaviours.Running(long_name)]
    )
    root.tick_once()
    out = tmp_path / "t.svg"
    draw_tree_svg(root, str(out))
    svg = out.read_text()
    assert "…" not in svg
    text = "".join(re.findall(r">([^<>]+)</text>", svg)).replace("\n", "")
    assert long_name in text.replace(" ", "")
    for status in (Status.SUCCESS, Status.RUNNING):
        assert STATUS_FILL[status][0] in svg, status


def _grid() -> SemanticGrid:
    occ = np.zeros((40, 60), bool)
    occ[5:8, 10:50] = True
    cost = np.ones((40, 60), np.float32)
    cost[occ] = np.inf
    cost[20:30, 20:40] += 100.0  # an avoided lawn
    return SemanticGrid(-1.0, -1.0, 0.1, occ, np.ones_like(occ), np.zeros((40, 60, 2), np.float32), cost)


def _cluster(label: str, lo: list[float], hi: list[float]) -> Cluster:
    lo_, hi_ = np.array(lo + [0.0]), np.array(hi + [0.5])
    return Cluster((lo_ + hi_) / 2, hi_ - lo_, lo_, hi_, 10, 0.9, label, np.zeros((10, 3)))


def _pixels_of(image: np.ndarray, colour: str, tol: float = 0.06) -> int:
    rgb = np.array([int(colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return int((np.abs(image[..., :3] - rgb).max(axis=-1) < tol).sum())


def test_the_map_has_a_legend_entry_for_every_layer_and_draws_them(tmp_path: Path) -> None:
    import matplotlib.image

    grid = _grid()
    lethal = np.isinf(grid.cost)
    avoided = np.zeros_like(lethal)
    avoided[20:30, 20:40] = True
    T = np.eye(4)
    T[:2, 3] = [3.0, 2.0]
    layers = MapLayers(
        grid=grid,
        impassable=lethal,
        avoided=avoided,
        avoid_texts=["lawn"],
        query="mug",
        points=np.array([[1.0, 1.0, 0.5], [1.1, 1.0, 0.5]]),
        scores=np.array([0.9, 0.2]),
        driven=np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.2], [2.0, 1.0, 0.3]]),
        planned=np.array([[2.0, 1.0], [3.0, 2.0]]),
        goal=T,
        viewpoints=[Viewpoint("frontier", 1.0, 3.0, None, 1.0), Viewpoint("search_view", 2.5, 2.0, 0.5, 9.0)],
        clusters={
            "receptacle": _cluster("table", [2.5, 2.5], [3.5, 3.0]),
            "object": _cluster("mug", [3.0, 2.6], [3.1, 2.7]),
        },
        grasp=T,
    )
    out = tmp_path / "map.png"
    labels = draw_layers(out, layers, "t")
    joined = " | ".join(labels)
    for words in (
        "darker = costlier",
        "impassable",
        "avoided: lawn",
        "driven",
        "planned",
        "goal",
        "exploration viewpoints",
        "object-search viewpoints",
        "receptacle: table",
        "object: mug",
        "grasp",
    ):
        assert words in joined, (words, labels)
    image = matplotlib.image.imread(out)
    assert _pixels_of(image, COLOURS["impassable"]) > 200  # the lethal band, in its own colour
    assert _pixels_of(image, COLOURS["frontier"]) > 5
    avoided_rgb = "#" + "".join(f"{round(v * 255):02x}" for v in _blend(COLOURS["avoided"], AVOIDED_ALPHA))
    assert _pixels_of(image, avoided_rgb, tol=0.03) > 1000  # the lawn, in the colour its legend shows


def test_no_legend_entry_for_a_layer_that_is_not_there(tmp_path: Path) -> None:
    grid = _grid()
    labels = draw_layers(
        tmp_path / "m.png",
        MapLayers(grid=grid, impassable=np.zeros(grid.shape, bool), avoided=np.zeros(grid.shape, bool)),
    )
    assert not any("impassable" in label or "avoided" in label for label in labels)


def test_viewpoints_come_from_the_skills_log_events() -> None:
    events = [
        {"event": "frontier", "t": 1.0, "goal": [1.0, 2.0]},
        {"event": "object_approach", "t": 5.0, "goal": [3.0, 1.0, 1.57], "kind": "standoff"},
        {"event": "object_approach", "t": 6.0, "kind": "nudge"},
        {"event": "base_goal", "t": 2.0, "goal": [4.0, 4.0, 0.0]},
        {"event": "status", "t": 0.0},
    ]
    kinds = [(v.kind, v.x, v.y) for v in viewpoints_from(events)]
    assert kinds == [("frontier", 1.0, 2.0), ("search_view", 3.0, 1.0), ("nav_goal", 4.0, 4.0)]
