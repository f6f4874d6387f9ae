"""Blackboard keys shared between skills: what each skill writes for the next one.

Keys are absolute (`/geff/...`) so a tree built by the executive and a skill ticked alone in a
test see the same entries. Each skill registers the ones it reads (READ) and writes (WRITE) in its
constructor; `py_trees.display.unicode_blackboard()` shows who uses what.

| key | type | written by | read by |
|---|---|---|---|
| RECEPTACLE_CLUSTER | perception.types.Cluster | navigate_to | search_object |
| BASE_GOAL | 4x4 T_map_base goal | navigate_to | reports |
| BASE_PATH | (N, 2) map xy path, m | navigate_to, explore | reports |
| OBJECT_CLUSTER | Cluster | search_object | wrist_multiview, part_query |
| PART_CLUSTER | Cluster | part_query | reports |
| GRASP_PLAN | motion grasp plan (pre-grasp, approach, push, lift) | part_query | grasp |
| GRASP_HELD | bool | grasp | reports |
| SEEN_TARGETS | dict text -> Cluster | explore | navigate_to (hint) |
| SEARCHED_RECEPTACLES | list[Cluster], where a search found nothing | search_object | its AnotherReceptacle recovery |
| VIEWS_DONE | int, wrist views integrated | wrist_multiview | reports |
| FAILURE | dict(skill=..., reason=...) | any skill, guards | the runner's report |
"""

from __future__ import annotations

RECEPTACLE_CLUSTER = "/geff/receptacle_cluster"
BASE_GOAL = "/geff/base_goal"
BASE_PATH = "/geff/base_path"
OBJECT_CLUSTER = "/geff/object_cluster"
PART_CLUSTER = "/geff/part_cluster"
GRASP_PLAN = "/geff/grasp_plan"
GRASP_HELD = "/geff/grasp_held"
SEEN_TARGETS = "/geff/seen_targets"
SEARCHED_RECEPTACLES = "/geff/searched_receptacles"
VIEWS_DONE = "/geff/views_done"
FAILURE = "/geff/failure"
