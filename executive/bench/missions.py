"""`geff bench missions`: the paper's evaluation protocol (Table I and the qualitative tasks) in simulation.

    geff bench missions [--trials N] [--seed S] [--backend projection|geff] [--procedural K]
                        [--suite default|quick|table2] [--jobs J] [--only TEXT] [--out results.json]
                        [--reports DIR]
    geff bench missions --ablation [--trials N] [--seed S] [--checkpoint A.pt] [--no-aux-checkpoint B.pt]

Suites of trials, each a full mission run by the runner against the simulated robot, with the
outcome checked from the simulator's ground truth (never from the tree's own status):

- object-level (Table I, left): in each indoor world (lab, meeting room, kitchen, office), an
  object on a receptacle chosen from the seed: explore -> navigate_to -> search_object -> grasp.
  `nav_success`: the base ended within reach of the receptacle; `object_success`: that object is
  held and lifted (the paper's mobile-manipulation success).
- part-level (Table I, right): mug-handle, tool-grip, cart-bar, each on an object of that kind
  chosen from the seed; `part_success`: held by that part.
- `overall_success` = mean(object_success, part_success), as the paper averages them.
- scene change (Table IV): an object the jaws fit, in one of the indoor worlds, is put on its
  receptacle after the initial scan (`scene_change_trial`); `scene_change_success`.
- semantic navigation near a lawn (Fig. 1(e)): `lawn_path_fraction`, the share of the path
  length driven on the lawn (target 0), and `lawn_time_to_goal_s`.
- a person walking in (Fig. 1(a)): the person walks in through the door and stops in the robot's
  way to the workbench, just before the robot gets there (`crossing_person`); `person_collisions`
  (contacts between robot and person, target 0), `person_closest_m` (closest approach, centre
  to centre), `person_replans` (paths planned during the trial) and `person_nav_success`.
- `frame_to_answer_s`: median wall time from a head frame's arrival to the answer of a text
  query (integrate + locate), the paper's latency column, measured on this machine.
- procedural (default suite: ten per trial): object-level trials in `procedural:K` worlds, K
  drawn from the trial's seed (held out: never tuned on); `--procedural K` adds K more.
- object trials (object, procedural) ask only for objects some cross-section of which fits the
  Z1's jaws (`graspability`: the robot's grasp planner on the library's exact geometry, from
  above or a side; docs/sim.md lists them).
- refusal: in each indoor world, an object no cross-section of which fits; a success only if the
  robot refuses within 30 s of simulated time of reaching its receptacle, naming the width and
  the jaws' 68 mm (`sim.judge.refusal_check`): `refusal_success`.
- every rate has a 95 % Wilson interval (`intervals`, and `n`, the trials it counts).
- `--ablation` (geff backend only; suite `table2` unless `--suite` is given): the auxiliary-input
  ablation (Table II). Every object-level trial in the meeting room and the kitchen (the paper's
  Table II worlds) runs twice, on the same randomised world and seed: with `--checkpoint` (aux
  input, the shipped `geff_small.pt`) and with `--no-aux-checkpoint` (`geff_small_noaux.pt`).
  `ablation: {aux: {nav_success, object_success, n}, no_aux: {...}}`; the headline rates are the
  aux run's (the no-aux trials count only in `ablation`).

Each trial randomises, from `--seed`: the robot's start pose (±0.25 m, ±25°), the objects'
placements on their receptacles (±3 cm), the camera and simulated-teacher noise seeds, and the
words of its queries: an object or part is asked for by another name people use for it ("cup"
for a mug, "handle" for a tool's grip; `sim.object_library`) in `PARAPHRASE_SHARE` of the
queries where one exists (`paraphrased_share` reports the share drawn). Rates are in [0, 1].

`belief_truth_agreement` is the share of trials whose robot outcome (the tree's success) equals
ground truth's `task_success` for the task as asked (a refusal trial's task is the fetch: a
robot that refuses claims no success, and truth agrees when nothing was held; the refusal's own
judgement is `refusal_success`); `false_successes` lists the trials where the robot claimed a
success that ground truth denies.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

INDOOR_WORLDS = ("lab", "meeting_room", "kitchen", "office")
PART_TASKS = {  # name -> (object label, part, worlds holding such objects)
    "mug-handle": ("mug", "handle", ("kitchen", "meeting_room")),
    "tool-grip": ("screwdriver", "grip", ("lab",)),
    "cart-bar": ("cart", "bar", ("lab", "office", "meeting_room")),
}
SUITES: dict[str, dict[str, Any]] = {
    # trials per group and trial index
    "default": {
        "object": INDOOR_WORLDS,
        "part": tuple(PART_TASKS),
        "scene_change": 1,
        "lawn": 1,
        "person": 1,
        "procedural": 10,
        "refusal": INDOOR_WORLDS,
    },
    "quick": {"object": ("kitchen",), "part": ("mug-handle",), "scene_change": 0, "lawn": 1, "person": 0},
    "table2": {"object": ("meeting_room", "kitchen"), "part": (), "scene_change": 0, "lawn": 0, "person": 0},
}
Z95 = 1.959964
"""z of a two-sided 95 % interval."""
PARAPHRASE_SHARE = 0.75
"""Of the queries whose object or part has other names, the share asked by one of those."""
ABLATION_WORLDS = ("meeting_room", "kitchen")  # the paper's Table II worlds
ABLATION_GROUP = "ablation:no_aux"  # object-level trials re-run with the no-aux checkpoint


@dataclass
class Trial:
    """One benchmark run and what the simulator says happened."""

    group: str  # object | part:<task> | scene_change | lawn | person | procedural | refusal
    world: str
    description: str
    seed: int
    success: bool = False
    checks: dict[str, bool] = field(default_factory=dict)
    failed_phase: str | None = None
    reason: str | None = None
    elapsed_s: float = 0.0
    wall_s: float = 0.0
    lawn_fraction: float | None = None
    person_collisions: int = 0
    closest_person_m: float | None = None
    replans: int = 0
    robot_success: bool = False  # what the robot believed: the tree ended in success
    task_done: bool | None = None  # ground truth of the task as asked, where it is not `success` (refusal)
    paraphrased: int = 0  # queries (object, part) asked by another name than the label
    queries: int = 0
    startup_s: float = 0.0  # wall s from the trial's start to its first tick


def _task_done(trial: Trial) -> bool:
    """Ground truth of the task as the robot was asked it (a refusal trial's: the fetch)."""
    return trial.success if trial.task_done is None else trial.task_done


def _rng_for(seed: int, *words: str) -> np.random.Generator:
    return np.random.default_rng([seed, *[sum(w.encode()) * 131 + len(w) for w in words]])


def randomised_world(name: str, rng: np.random.Generator) -> Any:
    """A copy of world `name` with the start pose and object placements jittered."""
    from sim.catalog import load_world
    from sim.world_spec import check_world

    spec = load_world(name)
    x, y, yaw = spec.robot_start
    for _ in range(20):
        start = (
            round(x + rng.uniform(-0.25, 0.25), 3),
            round(y + rng.uniform(-0.25, 0.25), 3),
            round(yaw + rng.uniform(-25, 25), 2),
        )
        objects = tuple(
            o.model_copy(
                update={
                    "at": (round(o.at[0] + rng.uniform(-0.03, 0.03), 3), round(o.at[1] + rng.uniform(-0.03, 0.03), 3))
                }
            )
            if o.on
            else o
            for o in spec.objects
        )
        candidate = spec.model_copy(update={"robot_start": start, "objects": objects})
        try:
            return check_world(candidate, source=f"{name} (randomised)")
        except ValueError:
            continue
    return spec


def crossing_person(spec: Any, rng: np.random.Generator, target: str, robot_speed: float = 0.45) -> Any:
    """`spec` with its people replaced by one who walks in through the door and stops in the robot's way.

    The person starts just inside the door and walks to a point 45-60 % of the way from the
    robot's start to `target`, timed (with jitter from `rng`) to get there 1-2 s before a robot
    driving straight at `robot_speed` m/s would, and stands there: the robot has to see them,
    plan round them and not touch them. People in the simulator do not dodge, so the person
    never walks on through where the robot may be standing (that would be their collision,
    not the robot's). A person walking somewhere else in the room would test nothing.
    """
    from sim.world_spec import Person, check_world

    start = np.array(spec.robot_start[:2], dtype=float)
    goal = np.array(next(r.pose[:2] for r in spec.receptacles if r.label == target or r.name == target), dtype=float)
    # Just inside the world's door (its people's second waypoint; the first is outside).
    door = np.array(spec.people[0].waypoints[min(1, len(spec.people[0].waypoints) - 1)], dtype=float)
    on_path = start + rng.uniform(0.45, 0.6) * (goal - start)
    speed = 0.8
    robot_there = float(np.linalg.norm(on_path - start)) / robot_speed
    start_time = max(0.0, robot_there - float(np.linalg.norm(on_path - door)) / speed - rng.uniform(1.0, 2.0))
    person = Person(
        name="visitor",
        waypoints=(tuple(float(v) for v in door.round(3)), tuple(float(v) for v in on_path.round(3))),
        speed=speed,
        start_time=round(start_time, 2),
    )
    return check_world(spec.model_copy(update={"people": (person,)}), source=f"{spec.name} (person in the way)")


def _object_label(obj: Any) -> str:
    from sim.object_library import TEMPLATES

    return obj.label or (TEMPLATES[obj.template].label if obj.template else obj.name)


def _names(obj: Any) -> tuple[tuple[str, ...], dict[str, tuple[str, ...]]]:
    """The names people use for an object (its label first) and for each of its parts."""
    from sim.object_library import resolve

    resolved = resolve(obj, lambda name: (0.5, 0.5, 0.5, 1.0))
    return resolved.names or (resolved.label,), resolved.part_names


def paraphrase(names: tuple[str, ...], rng: np.random.Generator) -> tuple[str, bool]:
    """A phrase for a query: another of `names` (after the label) in `PARAPHRASE_SHARE` of the
    draws where there is one, else the label. Returns (phrase, paraphrased?)."""
    if len(names) > 1 and rng.random() < PARAPHRASE_SHARE:
        return str(names[1 + int(rng.integers(len(names) - 1))]), True
    return names[0], False


@dataclass(frozen=True)
class Graspability:
    """Whether some cross-section of an object fits the jaws: `fits`, the part it is on, and
    its width (m; the narrowest over all parts when none fits); `whole_fits`: the jaws close on
    the object as a whole (what an object-level fetch, naming no part, plans on: a mug fits by
    its handle, but not as a whole)."""

    fits: bool
    part: str
    width: float
    whole_fits: bool = False


GRASP_APPROACHES = ((0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))
"""Approaches (object frame) tried for `graspability`: from above and from the four sides."""


@lru_cache(maxsize=1024)
def _graspability_of(geoms: tuple[Any, ...]) -> Graspability:
    """The robot's own grasp planner (`motion.grasp.plan_grasp`) on the library's exact surface
    points, the object resting on its support (z 0 in its frame), approached from above or any
    side: what fits is what the robot could hold if perception measured it perfectly."""
    from sim.object_library import part_points

    parts = part_points(geoms, spacing=0.005)
    everything = np.vstack(list(parts.values()))
    best: Graspability | None = None
    for part, points in parts.items():
        fits, width = _fits(points, everything)
        candidate = Graspability(fits, part, width)
        if best is None or (candidate.fits, -candidate.width) > (best.fits, -best.width):
            best = candidate
    assert best is not None
    whole = best.fits if len(parts) == 1 else _whole_fits_of(geoms)
    return Graspability(best.fits, best.part, best.width, whole)


def _fits(points: NDArray[np.float64], everything: NDArray[np.float64]) -> tuple[bool, float]:
    """(the grasp planner plans on `points` from some approach, the width it measured (m))."""
    from motion.grasp import GraspError, plan_grasp

    width = math.inf
    for approach in GRASP_APPROACHES:
        try:
            plan = plan_grasp(points, everything, approach=np.array(approach))
        except GraspError as error:
            width = min(width, _width_in(str(error)))
            continue
        return True, round(plan.part_thickness, 4)
    return False, width


def _width_in(reason: str) -> float:
    """The width (m) a grasp refusal names ("part is 52 mm thick"), inf where it names none."""
    match = re.search(r"part is (\d+) mm thick", reason)
    return float(match.group(1)) / 1000 if match else math.inf


def graspability(obj: Any) -> Graspability:
    """`Graspability` of a world's object from its shape in the object library."""
    return _graspability_of(_geoms(obj))


def whole_fits(obj: Any) -> bool:
    """`Graspability.whole_fits` alone (what an object-level trial asks), without planning on
    each part of a many-part object."""
    return _whole_fits_of(_geoms(obj))


@lru_cache(maxsize=1024)
def _whole_fits_of(geoms: tuple[Any, ...]) -> bool:
    from sim.object_library import part_points

    everything = np.vstack(list(part_points(geoms, spacing=0.005).values()))
    return _fits(everything, everything)[0]


def _geoms(obj: Any) -> tuple[Any, ...]:
    """The object's geoms in one colour: the cache key of its shape (a procedural world paints
    every object its own colour)."""
    from sim.object_library import resolve

    return resolve(obj.model_copy(update={"rgba": None}), lambda name: (0.5, 0.5, 0.5, 1.0)).geoms


def _receptacle_label(spec: Any, name: str) -> str:
    return next(r.label for r in spec.receptacles if r.name == name)


def _fetch_steps(target: str, obj: str, part: str | None, avoid: list[str] | None = None) -> list[dict[str, Any]]:
    steps: list[dict[str, Any]] = [
        {"explore": {"until": [target]}},
        {"navigate_to": {"target": target, "avoid": avoid or []}},
        {"search_object": {"object": obj, "within": target}},
    ]
    if part:
        steps += [{"wrist_multiview": {"views": 3}}, {"part_query": {"part": part}}]
    return steps + [{"grasp": {"method": "open_push_close"}}]


def perception_config(backend: str, checkpoint: str | None = None) -> dict[str, Any]:
    """A mission's `perception:` mapping: the backend, and for geff the checkpoint file."""
    if backend == "geff" and checkpoint:
        return {"backend": "geff", "geff": {"checkpoint": str(checkpoint)}}
    return {"backend": backend}


def _mission(name: str, world: str, steps: list[dict[str, Any]], perception: dict[str, Any], seed: int) -> Any:
    from executive.missions.model import validate_mission

    return validate_mission({"name": name, "world": world, "steps": steps, "seed": seed, "perception": perception})


def plan_trials(suite: str, trials: int, seed: int, procedural: int) -> list[tuple[str, str, Any, Any]]:
    """(group, description, mission, world spec) for every trial, all drawn from `seed`."""
    plan: list[tuple[str, str, Any, Any]] = []
    groups = SUITES[suite]
    for trial in range(trials):
        for world in groups["object"]:
            rng = _rng_for(seed, "object", world, str(trial))
            spec = randomised_world(world, rng)
            trial_object = _fetch_trial("object", world, spec, whole_fits, rng)
            if trial_object is not None:
                plan.append(trial_object)
        for task in groups["part"]:
            label, part, worlds = PART_TASKS[task]
            rng = _rng_for(seed, "part", task, str(trial))
            world = worlds[int(rng.integers(len(worlds)))]
            spec = randomised_world(world, rng)
            candidates = [o for o in spec.objects if o.on and _object_label(o) == label and o.appear_at is None]
            obj = candidates[int(rng.integers(len(candidates)))]
            target = _receptacle_label(spec, obj.on)
            object_names, part_names = _names(obj)
            said_object, object_said = paraphrase(object_names, rng)
            said_part, part_said = paraphrase(part_names.get(part, (part,)), rng)
            plan.append(
                (
                    f"part:{task}",
                    f"grasp the {said_object} by its {said_part} on the {target} ({world})",
                    (
                        f"part-{task}",
                        world,
                        _fetch_steps(target, said_object, said_part),
                        (int(object_said) + int(part_said), 2),
                    ),
                    spec,
                )
            )
        for k in range(groups["scene_change"]):
            trial_scene = scene_change_trial(seed, trial, k)
            if trial_scene is not None:
                plan.append(trial_scene)
        for _ in range(groups["lawn"]):
            spec = randomised_world("parking_lot", _rng_for(seed, "lawn", str(trial)))
            steps = [{"explore": {"until": ["car trunk"]}}, {"navigate_to": {"target": "car trunk", "avoid": ["lawn"]}}]
            plan.append(
                (
                    "lawn",
                    "go to the car trunk and stay off the lawn (parking lot)",
                    ("lawn", "parking_lot", steps),
                    spec,
                )
            )
        for _ in range(groups["person"]):
            rng = _rng_for(seed, "person", str(trial))
            spec = crossing_person(randomised_world("lab", rng), rng, "workbench")
            steps = [
                {"explore": {"until": ["workbench"]}},
                {"navigate_to": {"target": "workbench", "avoid": ["person"]}},
            ]
            plan.append(("person", "go to the workbench while a person walks in (lab)", ("person", "lab", steps), spec))
        for world in groups.get("refusal", ()):
            rng = _rng_for(seed, "refusal", world, str(trial))
            spec = randomised_world(world, rng)
            trial_refusal = _fetch_trial("refusal", world, spec, _too_wide, rng, ", too wide for the jaws")
            if trial_refusal is not None:
                plan.append(trial_refusal)
        extra = procedural if trial == 0 else 0
        for k in range(int(groups.get("procedural", 0)) + extra):
            trial_procedural = procedural_trial(seed, trial, k)
            if trial_procedural is not None:
                plan.append(trial_procedural)
    return plan


def procedural_seed(seed: int, trial: int, k: int, attempt: int = 0) -> int:
    """The K of the k-th `procedural:K` world of a trial, drawn from the bench seed (`attempt`:
    the next draw, when a world holds nothing the jaws fit)."""
    return int(_rng_for(seed, "procedural-world", str(trial), str(k), str(attempt)).integers(1_000_000))


PROCEDURAL_DRAWS = 20
"""Worlds drawn for one procedural trial until one holds an object the jaws fit."""


def procedural_trial(seed: int, trial: int, k: int) -> tuple[str, str, Any, Any] | None:
    """An object trial in a procedural world: the first of `PROCEDURAL_DRAWS` drawn worlds that
    holds an object the jaws fit (None when none does)."""
    from sim.catalog import procedural_world

    for attempt in range(PROCEDURAL_DRAWS):
        world_seed = procedural_seed(seed, trial, k, attempt)
        rng = _rng_for(seed, "procedural", str(trial), str(k), str(attempt))
        drawn = _fetch_trial("procedural", f"procedural:{world_seed}", procedural_world(world_seed), whole_fits, rng)
        if drawn is not None:
            return drawn
    return None


SCENE_CHANGE_APPEAR_S = (2.0, 6.0)
"""Simulated s (drawn uniformly) at which a scene-change trial's object is put on its receptacle:
after the head camera's first frames from the start pose (the map then holds the receptacle
without it), before the robot can have driven there and searched (a search ended at 18 s, an
object put there at 17 s: later times test the clock, not the map's update)."""


def scene_change_trial(seed: int, trial: int, k: int) -> tuple[str, str, Any, Any] | None:
    """The paper's scene change (Table IV): an object the jaws fit is put on its receptacle after
    the initial scan. The world is the first of the indoor scenes, in an order drawn from the
    seed, holding such an object; the object is drawn as an object trial's is, and then appears
    at a time drawn from `SCENE_CHANGE_APPEAR_S` (it is absent from the map the robot began)."""
    rng = _rng_for(seed, "scene", str(trial), str(k))
    for i in rng.permutation(len(INDOOR_WORLDS)):
        world = INDOOR_WORLDS[int(i)]
        spec = randomised_world(world, rng)
        obj = _eligible_object(spec, whole_fits, rng)
        if obj is None:
            continue
        appear_at = round(float(rng.uniform(*SCENE_CHANGE_APPEAR_S)), 1)
        late = obj.model_copy(update={"appear_at": appear_at})
        spec = spec.model_copy(update={"objects": tuple(late if o is obj else o for o in spec.objects)})
        target = _receptacle_label(spec, obj.on)
        label, said = paraphrase(_names(obj)[0], rng)
        return (
            "scene_change",
            f"fetch the {label} put on the {target} after the scan, at {appear_at:.0f} s ({world})",
            ("scene-change", world, _fetch_steps(target, label, None), (int(said), 1)),
            spec,
        )
    return None


def _too_wide(obj: Any) -> bool:
    return not graspability(obj).fits


def _fetch_trial(
    group: str,
    world: str,
    spec: Any,
    eligible: Callable[[Any], bool],
    rng: np.random.Generator,
    note: str = "",
) -> tuple[str, str, Any, Any] | None:
    """An object-level fetch trial of one of the world's objects on a support from the start for
    which `eligible` holds, drawn uniformly from `rng` and asked for by a name that may be a
    paraphrase; `note` is added to the description. None when no object is eligible.

    The objects are visited in an order drawn from `rng` and the first eligible one is taken:
    uniform over the eligible ones, as drawing from the full list would be, but `eligible` (a
    grasp plan per object) runs only until one is found."""
    obj = _eligible_object(spec, eligible, rng)
    if obj is None:
        return None
    target = _receptacle_label(spec, obj.on)
    label, said = paraphrase(_names(obj)[0], rng)
    return (
        group,
        f"fetch the {label} from the {target}{note} ({world})",
        (group, world, _fetch_steps(target, label, None), (int(said), 1)),
        spec,
    )


def _eligible_object(spec: Any, eligible: Callable[[Any], bool], rng: np.random.Generator) -> Any | None:
    """A world's object on a support from the start for which `eligible` holds, uniform over
    those (visited in an order drawn from `rng`, `eligible` run only until one holds)."""
    present = [o for o in spec.objects if o.on and o.appear_at is None]
    return next((present[i] for i in rng.permutation(len(present)) if eligible(present[i])), None)


def run_trial(
    group: str,
    description: str,
    recipe: tuple[str, str, list[dict[str, Any]]],
    spec: Any,
    seed: int,
    perception: dict[str, Any],
    image_size: tuple[int, int] | None,
    report_dir: Path | None,
    max_time: float,
) -> Trial:
    from executive.run.runner import RunConfig, run_mission
    from executive.sessions.sim import SimSession

    start = time.perf_counter()
    name, world, steps = recipe[:3]
    mission = _mission(name, world, steps, perception, seed)
    trial = Trial(group, world, description, seed)
    if len(recipe) > 3:
        trial.paraphrased, trial.queries = recipe[3]
    session = SimSession.open(mission, image_size=image_size, world=spec, faults=os.environ.get("GEFF_SIM_FAULTS"))
    config = RunConfig(
        report_dir=report_dir,
        progress=False,
        max_time=max_time,
        write_pictures=report_dir is not None,
        image_size=image_size,
    )

    def first_tick(tick: int, _session: Any) -> None:  # start-up: up to the end of the first tick
        if tick == 1:
            trial.startup_s = round(time.perf_counter() - start, 3)

    result = run_mission(mission, config, session=session, on_tick=first_tick)
    truth = result.ground_truth or {}
    trial.checks = dict(truth.get("checks", {}))
    trial.success = bool(truth.get("task_success"))
    trial.robot_success = bool(result.success)
    trial.failed_phase = next((f"{p.index + 1} {p.step}" for p in result.phases if p.status != "success"), None)
    trial.reason = None if trial.success else (result.reason or "goal not met in the simulator")
    trial.elapsed_s, trial.wall_s = result.elapsed, result.wall_s
    trial.lawn_fraction = truth.get("avoid_path_fraction", {}).get("lawn")
    trial.person_collisions = int(truth.get("person_collisions", 0))
    trial.closest_person_m = truth.get("closest_person_m")
    trial.replans = sum(1 for e in result.events if e.get("event") == "base_plan")
    if group == "refusal":
        trial.task_done = trial.success
        trial.checks = {"refused": refused(spec, steps, result)}
        trial.success = trial.checks["refused"]
        trial.reason = None if trial.success else f"not refused in time with the width: {result.reason}"
    return trial


def refused(spec: Any, steps: list[dict[str, Any]], result: Any) -> bool:
    """The refusal judge for a trial asking for what the jaws cannot hold (`sim.judge`)."""
    from sim.judge import arrival_time, receptacles_named, refusal_check

    within = next((s["search_object"].get("within") for s in steps if "search_object" in s), None)
    arrivals = [arrival_time(r, result.trajectory, result.elapsed) for r in receptacles_named(spec, within)]
    arrived = min((a for a in arrivals if a is not None), default=None)
    return refusal_check(bool(result.success), result.reason, float(result.elapsed), arrived)


def _safe_trial(job: tuple[Any, ...], total: int, index: int) -> Trial:
    """One trial; a trial that raises is a failed trial with the error as its reason."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    group, description, recipe, spec, seed = job[:5]
    print(f"[{index + 1}/{total}] {description} ...", file=sys.stderr, flush=True)
    try:
        trial = run_trial(*job)
    except Exception as error:  # one broken trial must not lose the others
        trial = Trial(group, recipe[1], description, seed, reason=f"{type(error).__name__}: {error}")
    outcome = "ok" if trial.success else f"FAILED: {_why(trial)}"
    print(
        f"[{index + 1}/{total}] {outcome} (sim {trial.elapsed_s:.0f} s, wall {trial.wall_s:.0f} s)",
        file=sys.stderr,
        flush=True,
    )
    return trial


def frame_to_answer(
    perception_cfg: dict[str, Any], image_size: tuple[int, int] | None, repeats: int = 5
) -> float | None:
    """Median wall seconds from a head frame to the answer of a text query (integrate + locate)."""
    from perception.service import make_perception
    from sim.harness import SimHarness

    kwargs = {"image_size": image_size} if image_size else {}
    with SimHarness("kitchen", seed=0, **kwargs) as harness:
        perception = make_perception(perception_cfg)
        harness.step(0.1)
        samples = []
        for i in range(repeats):
            frame = harness.head_camera.capture()
            start = time.perf_counter()
            perception.integrate(frame)
            perception.locate("kitchen counter")
            samples.append(time.perf_counter() - start)
            harness.step(0.2)
    return round(statistics.median(samples), 4) if samples else None


def _rate(values: list[bool]) -> float | None:
    return round(sum(values) / len(values), 4) if values else None


def wilson(successes: int, n: int, z: float = Z95) -> list[float] | None:
    """The Wilson score interval [low, high] of a rate of `successes` in `n` (None for n = 0)."""
    if n <= 0:
        return None
    p = successes / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4)]


def _why(t: Trial) -> str:
    """'PHASE: reason' (the runner's reasons already start with their phase)."""
    reason = t.reason or "goal not met in the simulator"
    if t.failed_phase and not reason.startswith(t.failed_phase):
        return f"{t.failed_phase}: {reason}"
    return reason


def summarise(trials: list[Trial]) -> dict[str, Any]:
    obj = [t for t in trials if t.group in ("object", "procedural")]
    part = [t for t in trials if t.group.startswith("part:")]
    object_success = _rate([t.checks.get("object_held", False) for t in obj])
    part_success = _rate([t.checks.get("part_held", False) for t in part])
    rates = [r for r in (object_success, part_success) if r is not None]
    lawn = [t.lawn_fraction for t in trials if t.group == "lawn" and t.lawn_fraction is not None]
    lawn_goal_times = [t.elapsed_s for t in trials if t.group == "lawn" and t.success]
    person = [t for t in trials if t.group == "person"]
    closest = [t.closest_person_m for t in person if t.closest_person_m is not None]
    reasons: dict[str, int] = {}
    for t in trials:
        if not t.success:
            key = _why(t)[:100]
            reasons[key] = reasons.get(key, 0) + 1
    per_part = {
        task: _rate([t.checks.get("part_held", False) for t in part if t.group == f"part:{task}"])
        for task in PART_TASKS
        if any(t.group == f"part:{task}" for t in part)
    }
    lawn_trials = [t for t in trials if t.group == "lawn"]
    counted: dict[str, list[bool]] = {
        "nav_success": [t.checks.get("reached_target", False) for t in obj + part],
        "object_success": [t.checks.get("object_held", False) for t in obj],
        "part_success": [t.checks.get("part_held", False) for t in part],
        "scene_change_success": [t.success for t in trials if t.group == "scene_change"],
        "lawn_nav_success": [t.checks.get("reached_target", False) for t in lawn_trials],
        "avoid_zero_share": [t.lawn_fraction == 0.0 for t in lawn_trials if t.lawn_fraction is not None],
        "person_nav_success": [t.checks.get("reached_target", False) for t in person],
        "person_collision_free": [t.person_collisions == 0 for t in person],
        "procedural_object_success": [t.checks.get("object_held", False) for t in trials if t.group == "procedural"],
        "refusal_success": [t.success for t in trials if t.group == "refusal"],
        "belief_truth_agreement": [t.robot_success == _task_done(t) for t in trials],
    }
    return {
        "nav_success": _rate([t.checks.get("reached_target", False) for t in obj + part]),
        "object_success": object_success,
        "part_success": part_success,
        "part_success_by_task": per_part,
        "overall_success": round(sum(rates) / len(rates), 4) if rates else None,
        "scene_change_success": _rate([t.success for t in trials if t.group == "scene_change"]),
        "lawn_path_fraction": round(statistics.mean(lawn), 4) if lawn else None,
        "lawn_nav_success": _rate([t.checks.get("reached_target", False) for t in trials if t.group == "lawn"]),
        "lawn_time_to_goal_s": round(statistics.median(lawn_goal_times), 2) if lawn_goal_times else None,
        "person_collisions": sum(t.person_collisions for t in person),
        "person_nav_success": _rate([t.checks.get("reached_target", False) for t in person]),
        "person_closest_m": round(min(closest), 3) if closest else None,
        "person_replans": sum(t.replans for t in person),
        "procedural_object_success": _rate(
            [t.checks.get("object_held", False) for t in trials if t.group == "procedural"]
        ),
        "belief_truth_agreement": _rate(counted["belief_truth_agreement"]),
        "refusal_success": _rate(counted["refusal_success"]),
        "avoid_zero_share": _rate(counted["avoid_zero_share"]),
        "person_collision_free": _rate(counted["person_collision_free"]),
        "intervals": {k: wilson(sum(v), len(v)) for k, v in counted.items() if v},
        "n": {k: len(v) for k, v in counted.items() if v},
        "false_successes": [t.description for t in trials if t.robot_success and not _task_done(t)],
        "paraphrased_share": (
            round(sum(t.paraphrased for t in trials) / sum(t.queries for t in trials), 4)
            if any(t.queries for t in trials)
            else None
        ),
        "failure_reasons": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        "trials": len(trials),
    }


def summarise_ablation(trials: list[Trial]) -> dict[str, dict[str, Any]]:
    """Table II: nav and object success in the ablation worlds, with and without the aux input."""

    def rates(chosen: list[Trial]) -> dict[str, Any]:
        return {
            "nav_success": _rate([t.checks.get("reached_target", False) for t in chosen]),
            "object_success": _rate([t.checks.get("object_held", False) for t in chosen]),
            "n": len(chosen),
        }

    aux = [t for t in trials if t.group == "object" and t.world in ABLATION_WORLDS]
    no_aux = [t for t in trials if t.group == ABLATION_GROUP]
    return {"aux": rates(aux), "no_aux": rates(no_aux)}


def _table(trials: list[Trial], summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="geff bench missions")
    for column in ("group", "task", "ok", "failed phase / reason", "sim s", "wall s"):
        table.add_column(column)
    for t in trials:
        why = "" if t.success else _why(t)[:70]
        table.add_row(
            t.group,
            t.description,
            "[green]yes" if t.success else "[red]no",
            why,
            f"{t.elapsed_s:.0f}",
            f"{t.wall_s:.0f}",
        )
    console = Console(stderr=True)
    console.print(table)
    keys = (
        "nav_success",
        "object_success",
        "part_success",
        "overall_success",
        "scene_change_success",
        "lawn_path_fraction",
        "person_collisions",
        "belief_truth_agreement",
        "frame_to_answer_s",
    )
    intervals = summary.get("intervals", {})
    figures = Table(title="figures (95 % Wilson intervals)")
    for column in ("figure", "value", "95 % interval", "n"):
        figures.add_column(column)
    for k in (*keys, "refusal_success", "procedural_object_success", "avoid_zero_share", "person_collision_free"):
        ci = intervals.get(k)
        figures.add_row(
            k, str(summary.get(k)), f"[{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "", str(summary.get("n", {}).get(k, ""))
        )
    console.print(figures)
    if "ablation" in summary:
        ablation = Table(title="auxiliary-input ablation (Table II: meeting room, kitchen)")
        for column in ("model", "nav_success", "object_success", "n"):
            ablation.add_column(column)
        for model, row in summary["ablation"].items():
            ablation.add_row(model, str(row["nav_success"]), str(row["object_success"]), str(row["n"]))
        console.print(ablation)


def _check_checkpoints(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, str]:
    """Settle backend/suite defaults for --ablation and check the geff checkpoint files up front.

    A wrong file is an argument error before any trial starts, not eleven failed trials.
    """
    if args.ablation:
        if args.backend == "projection":
            parser.error("--ablation compares geff checkpoints; it cannot run with --backend projection")
        args.backend = "geff"
        args.suite = args.suite or "table2"
        if not any(w in ABLATION_WORLDS for w in SUITES[args.suite]["object"]):
            parser.error(
                f"--ablation needs object trials in {' or '.join(ABLATION_WORLDS)}; suite {args.suite!r} has none"
            )
    args.backend = args.backend or "projection"
    args.suite = args.suite or "default"
    if args.backend != "geff":
        for flag, value in (("--checkpoint", args.checkpoint), ("--no-aux-checkpoint", args.no_aux_checkpoint)):
            if value:
                parser.error(f"{flag} is for the geff backend; add --backend geff or --ablation")
        return {}
    if args.no_aux_checkpoint and not args.ablation:
        parser.error("--no-aux-checkpoint is only used by --ablation")
    from perception.geff.backend import DEFAULT_CHECKPOINT
    from perception.geff.checkpoint import CheckpointError, read_checkpoint

    wanted = {"aux": (args.checkpoint or str(DEFAULT_CHECKPOINT), "--checkpoint", True)}
    if args.ablation:
        wanted["no_aux"] = (
            args.no_aux_checkpoint or str(DEFAULT_CHECKPOINT.with_name("geff_small_noaux.pt")),
            "--no-aux-checkpoint",
            False,
        )
    checkpoints = {}
    for role, (path, flag, aux_expected) in wanted.items():
        try:
            config = read_checkpoint(path).get("config", {})
        except CheckpointError as error:
            parser.error(f"{flag}: {error}")
        if args.ablation and bool(config.get("aux_input", True)) != aux_expected:
            parser.error(
                f"{flag}: {path} was trained {'without' if aux_expected else 'with'} the aux input "
                f"(config aux_input={config.get('aux_input')}); the ablation needs it "
                f"{'with' if aux_expected else 'without'}"
            )
        checkpoints[role] = str(path)
    return checkpoints


def main(argv: list[str]) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="geff bench missions", description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=1, help="trials per task (default 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--backend",
        choices=("projection", "geff"),
        default=None,
        help="perception backend (default projection; geff with --ablation)",
    )
    parser.add_argument("--procedural", type=int, default=0, metavar="K", help="add K procedural worlds")
    parser.add_argument(
        "--suite", choices=sorted(SUITES), default=None, help="which trials (default: default; table2 with --ablation)"
    )
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="Table II: object trials in meeting room and kitchen with and without aux input (geff)",
    )
    parser.add_argument("--checkpoint", default=None, help="geff checkpoint (default: the shipped geff_small.pt)")
    parser.add_argument(
        "--no-aux-checkpoint",
        default=None,
        help="geff checkpoint trained without aux input, for --ablation (default: geff_small_noaux.pt)",
    )
    parser.add_argument("--image-size", default=None, help="camera images WxH (default: the harness's)")
    parser.add_argument("--max-time", type=float, default=180.0, help="simulated seconds per trial")
    parser.add_argument("--jobs", type=int, default=1, help="trials run in parallel processes (default 1)")
    parser.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run the trials as Ray tasks: a local instance, or ADDRESS (auto, ray://host:port)",
    )
    parser.add_argument("--out", default="runs/bench_missions/results.json", help="results file")
    parser.add_argument("--reports", help="write each trial's full report under this folder")
    parser.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="TEXT",
        help="run only the trials whose task contains TEXT (repeatable), e.g. --only 'meeting'",
    )
    parser.add_argument(
        "--faults",
        default=None,
        metavar="SPEC",
        help="network faults on every trial's driver links, e.g. loss=0.1 (see executive.run.faults)",
    )
    args = parser.parse_args(argv)
    if args.faults:  # checked here; trials (in worker processes too) read it from the environment
        from executive.run.faults import ENV, FaultSpecError, parse_faults

        try:
            parse_faults(args.faults)
        except FaultSpecError as error:
            parser.error(str(error))
        os.environ[ENV] = args.faults
    else:
        os.environ.pop("GEFF_SIM_FAULTS", None)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    if args.trials < 1 or args.procedural < 0:
        parser.error("--trials must be >= 1 and --procedural >= 0")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    checkpoints = _check_checkpoints(parser, args)
    image_size = None
    if args.image_size:
        width, _, height = args.image_size.partition("x")
        if not (width.isdigit() and height.isdigit()):
            parser.error(f"--image-size must look like 320x240, got {args.image_size!r}")
        image_size = (int(width), int(height))

    wall0 = time.monotonic()
    plan = plan_trials(args.suite, args.trials, args.seed, args.procedural)
    if args.only:
        # Filter after planning so a trial keeps the world, seed and report folder it has in the full suite.
        chosen = [i for i, (_, description, _, _) in enumerate(plan) if any(t in description for t in args.only)]
        if not chosen:
            parser.error(
                f"--only {args.only}: no trial matches; tasks are: "
                + "; ".join(description for _, description, _, _ in plan)
            )
    else:
        chosen = list(range(len(plan)))
    jobs = []
    for i, (group, description, recipe, spec) in enumerate(plan):
        if i not in chosen:
            continue
        report_dir = Path(args.reports) / f"{i:03d}-{recipe[0]}" if args.reports else None
        jobs.append(
            (
                group,
                description,
                recipe,
                spec,
                args.seed * 10_000 + i,
                perception_config(args.backend, checkpoints.get("aux")),
                image_size,
                report_dir,
                args.max_time,
            )
        )
    if args.ablation:  # the same world and seed, the no-aux model: a paired comparison
        for job in list(jobs):
            if job[0] == "object" and job[2][1] in ABLATION_WORLDS:
                group, description, recipe, spec, seed, _, size, report_dir, max_time = job
                name, world, steps = recipe[:3]
                report_dir = report_dir.with_name(report_dir.name + "-noaux") if report_dir else None
                jobs.append(
                    (
                        ABLATION_GROUP,
                        description + " [no aux]",
                        (f"{name}-noaux", world, steps, *recipe[3:]),
                        spec,
                        seed,
                        perception_config("geff", checkpoints["no_aux"]),
                        size,
                        report_dir,
                        max_time,
                    )
                )
    if args.ray:
        from executive.bench.ray_trials import run_trials

        trials = run_trials(jobs, _safe_trial, args.ray, cpus=args.jobs if args.jobs > 1 else None)
    elif args.jobs > 1:
        import concurrent.futures
        import multiprocessing

        with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            trials = list(pool.map(_safe_trial, jobs, [len(jobs)] * len(jobs), range(len(jobs))))
    else:
        trials = [_safe_trial(job, len(jobs), i) for i, job in enumerate(jobs)]
    summary = summarise([t for t in trials if t.group != ABLATION_GROUP])
    if args.ablation:
        summary["ablation"] = summarise_ablation(trials)
        summary["ablation"]["aux"]["checkpoint"] = checkpoints["aux"]
        summary["ablation"]["no_aux"]["checkpoint"] = checkpoints["no_aux"]
        for t in trials:
            if t.group == ABLATION_GROUP and not t.success:
                key = "[no aux] " + _why(t)[:100]
                summary["failure_reasons"][key] = summary["failure_reasons"].get(key, 0) + 1
    from executive.bench.timing import timing_summary

    summary.update(timing_summary(trials))
    summary["frame_to_answer_s"] = frame_to_answer(perception_config(args.backend, checkpoints.get("aux")), image_size)
    summary.update(
        {
            "backend": args.backend,
            "seed": args.seed,
            "suite": args.suite,
            "faults": args.faults,
            "wall_s": round(time.monotonic() - wall0, 1),
        }
    )
    _table(trials, summary)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"summary": summary, "trials": [t.__dict__ for t in trials]}, indent=2) + "\n")
    summary["results_file"] = str(out)
    return summary
