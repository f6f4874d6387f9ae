"""World files: the built-in scenes, validation errors with file:line, procedural worlds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.catalog import BUILTIN_WORLDS, DEFAULT_WORLD, builtin_world_text, load_world, procedural_world
from sim.object_library import TEMPLATES, resolve
from sim.world_spec import WorldSpecError, parse_world

GRIPPER_OPENING = 0.08  # m, Z1 jaws fully open


def _all_objects():
    return [(w, o) for name in BUILTIN_WORLDS for w in [load_world(name)] for o in w.objects]


def test_builtin_worlds_have_the_papers_areas():
    areas = {name: load_world(name).area_m2 for name in BUILTIN_WORLDS}
    assert areas["lab"] == pytest.approx(25)
    assert areas["meeting_room"] == pytest.approx(30)
    assert areas["kitchen"] == pytest.approx(60)
    assert areas["office"] == pytest.approx(15)
    assert load_world("parking_lot").outdoor
    assert {r.label for r in load_world("parking_lot").regions} >= {"lawn", "road"}


def test_default_world_is_the_kitchen_with_a_mug_on_the_counter():
    w = load_world(DEFAULT_WORLD)
    assert w.name == "kitchen"
    on_counter = [o for o in w.objects if o.on == "kitchen_counter"]
    assert any(TEMPLATES[o.template].label == "mug" for o in on_counter)


def test_object_sets_match_the_paper():
    objs = [resolve(o, lambda n: (1, 1, 1, 1)) for _, o in _all_objects()]
    object_level = [o for o in objs if o.category in ("misc", "office", "culinary")]
    assert len(object_level) >= 17
    assert {o.category for o in object_level} == {"misc", "office", "culinary"}
    mugs = [o for o in objs if {g.part for g in o.geoms} >= {"body", "handle"}]
    tools = [o for o in objs if o.category == "tool" and "grip" in {g.part for g in o.geoms}]
    carts = [o for o in objs if o.category == "cart" and "bar" in {g.part for g in o.geoms}]
    assert len(mugs) >= 4 and len(tools) >= 4 and len(carts) >= 4


def test_a_person_walks_into_the_lab_and_scene_changes_exist():
    lab = load_world("lab")
    assert lab.people and lab.people[0].start_time > 0
    assert any(o.appear_at is not None for o in lab.objects)


def test_the_meeting_room_entrance_is_narrow_but_passable():
    room = load_world("meeting_room")
    widths = [d.width for wall in room.walls for d in wall.doorways]
    assert widths and min(widths) < 1.0
    assert min(widths) > 0.5 + 0.2  # the B1 body is about 0.5 m wide


@pytest.mark.parametrize("template", sorted(TEMPLATES))
def test_every_template_has_a_part_the_gripper_can_close_on(template):
    t = TEMPLATES[template]
    assert all(g.part for g in t.geoms)

    def thinnest(g):  # smallest full extent of a primitive, m
        if g.type == "box":
            return 2 * min(g.size)
        if g.type in ("cylinder", "capsule", "sphere"):
            return 2 * g.size[0]
        return 2 * min(g.size)

    assert min(thinnest(g) for g in t.geoms) < GRIPPER_OPENING - 0.005


def test_objects_rest_at_heights_the_arm_on_a_standing_b1_reaches():
    for world, obj in _all_objects():
        if obj.on is not None:
            assert 0.4 <= world.receptacle(obj.on).size[2] <= 0.95, (world.name, obj.name)


def test_a_yaml_error_names_file_line_and_field():
    text = builtin_world_text("lab").replace("speed: 0.7", "speed: -1")
    with pytest.raises(WorldSpecError) as exc:
        parse_world(text, source="lab.yaml")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "speed: -1" in s)
    assert str(exc.value).startswith(f"lab.yaml:{line}: people.0.speed: ")


def test_an_unknown_receptacle_reference_is_reported_at_its_line():
    text = builtin_world_text("kitchen").replace("on: kitchen_island, at: [-0.4", "on: kitchen_isle, at: [-0.4")
    with pytest.raises(WorldSpecError) as exc:
        parse_world(text, source="k.yaml")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "kitchen_isle," in s)
    assert f"k.yaml:{line}: objects.3.on: no receptacle named 'kitchen_isle'" in str(exc.value)


def test_unknown_keys_and_doorways_off_the_wall_are_rejected():
    text = """
name: bad
bounds: [[0, 0], [4, 4]]
walls:
  - {start: [0, 0], end: [4, 0], doorways: [{at: 3.9, width: 1.0}]}
colour: red
"""
    with pytest.raises(WorldSpecError) as exc:
        parse_world(text, source="bad.yaml")
    msg = str(exc.value)
    assert "bad.yaml:5: walls.0: " in msg and "outside the wall" in msg
    assert "bad.yaml:6: colour: Extra inputs are not permitted" in msg


def test_on_is_a_key_not_a_boolean():
    w = parse_world(
        "name: t\nbounds: [[0,0],[3,3]]\nreceptacles: [{name: t, kind: table, label: table, pose: [1,1,0], size: [1,1,0.7]}]\nobjects: [{name: m, template: mug, on: t}]\n"
    )
    assert w.objects[0].on == "t"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=200))
def test_arbitrary_text_only_ever_raises_the_world_error(text):
    try:
        parse_world(text, source="fuzz.yaml")
    except WorldSpecError as exc:
        assert all(line.startswith("fuzz.yaml") for line in exc.lines())


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=0, max_value=3), st.sampled_from(["0", "-3", "[]", "abc", "{}", "1e9", "null"]))
def test_corrupting_a_value_in_a_builtin_world_gives_a_located_error(which, value):
    lines = builtin_world_text("office").splitlines()
    targets = [i for i, s in enumerate(lines) if "size: [" in s]
    i = targets[which % len(targets)]
    start = lines[i].index("size: [")
    end = lines[i].index("]", start)
    lines[i] = lines[i][:start] + "size: " + value + lines[i][end + 1 :]
    try:
        parse_world("\n".join(lines), source="office.yaml")
    except WorldSpecError as exc:
        assert any(f"office.yaml:{i + 1}:" in line for line in exc.lines())


def test_procedural_worlds_are_a_function_of_the_seed():
    assert procedural_world(3) == procedural_world(3)
    assert procedural_world(3) != procedural_world(4)
    for seed in range(15):
        w = procedural_world(seed)
        assert w.receptacles and w.objects
        for r in w.receptacles:  # the robot's start is kept free
            assert math.dist(r.pose[:2], w.robot_start[:2]) > 0.8
    assert load_world("procedural:3") == procedural_world(3)


def test_unknown_world_name_is_a_clear_error():
    with pytest.raises(WorldSpecError, match="unknown world"):
        load_world("moon_base")


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=5),
    st.floats(0.1, 2.0),
    st.floats(0, 5),
    st.booleans(),
    st.floats(0, 30),
)
def test_people_stay_on_their_path_and_move_at_their_speed(points, speed, start, loop, t):
    from sim.world import person_position
    from sim.world_spec import Person

    p = Person(name="p", waypoints=tuple(points), speed=speed, start_time=start, loop=loop)
    x, y, _ = person_position(p, t)
    pts = np.array(points + ([points[0]] if loop else []))

    def dist_to_path(q):
        if len(pts) == 1:
            return float(np.linalg.norm(q - pts[0]))
        best = np.inf
        for a, b in zip(pts, pts[1:]):
            ab = b - a
            f = 0.0 if ab @ ab == 0 else np.clip((q - a) @ ab / (ab @ ab), 0, 1)
            best = min(best, float(np.linalg.norm(q - (a + f * ab))))
        return best

    assert dist_to_path(np.array([x, y])) < 1e-6
    x2, y2, _ = person_position(p, t + 0.1)
    assert math.hypot(x2 - x, y2 - y) <= speed * 0.1 + 1e-6


def test_overlapping_furniture_and_a_robot_starting_inside_things_are_rejected():
    text = """name: crowded
bounds: [[0, 0], [5, 5]]
robot_start: [1.0, 1.0, 0]
walls:
  - {start: [0, 1.1], end: [5, 1.1]}
receptacles:
  - {name: a, kind: table, label: table, pose: [3, 3, 0], size: [1.2, 0.8, 0.7]}
  - {name: b, kind: desk, label: desk, pose: [3.5, 3.2, 45], size: [1.2, 0.6, 0.7]}
  - {name: c, kind: shelf, label: shelf, pose: [1.2, 0.8, 90], size: [0.8, 0.4, 0.6]}
"""
    with pytest.raises(WorldSpecError) as exc:
        parse_world(text, source="c.yaml")
    lines = exc.value.lines()
    assert "c.yaml:8: receptacles.1.pose: 'b' overlaps 'a'" in lines
    assert "c.yaml:3: robot_start: the robot's body (1.0 x 0.5 m) starts inside 'c'" in lines
    assert "c.yaml:3: robot_start: the robot's body (1.0 x 0.5 m) starts inside walls.0" in lines
    assert len(lines) == 3


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=0, max_value=10_000))
def test_procedural_walkers_never_walk_through_walls_and_furniture_clears_walls(seed):
    from sim.world_spec import footprint, rectangles_overlap, wall_pieces

    w = procedural_world(seed)
    pieces = [p for wall in w.walls for p in wall_pieces(wall)]
    for r in w.receptacles:
        foot = footprint(r.pose[0], r.pose[1], r.size[0], r.size[1], math.radians(r.pose[2]))
        assert not any(rectangles_overlap(foot, p, margin=-0.05) for p in pieces)
    for person in w.people:
        pts = np.array(person.waypoints + ((person.waypoints[0],) if person.loop else ()))
        for a, b in zip(pts, pts[1:]):
            for f in np.linspace(0, 1, 60):
                x, y = a + f * (b - a)
                probe = footprint(x, y, 0.02, 0.02, 0.0)
                assert not any(rectangles_overlap(probe, p) for p in pieces), (seed, (x, y))


def test_objects_placed_inside_each_other_are_rejected():
    text = """name: stacked
bounds: [[0, 0], [4, 4]]
robot_start: [1, 1, 0]
receptacles: [{name: t, kind: table, label: table, pose: [3, 3, 0], size: [1.0, 0.6, 0.7]}]
objects:
  - {name: a, template: mug, on: t, at: [0.0, 0.0]}
  - {name: b, template: can, on: t, at: [0.05, 0.0]}
  - {name: c, template: can, on: t, at: [0.05, 0.0], appear_at: 5}
"""
    with pytest.raises(WorldSpecError) as exc:
        parse_world(text, source="s.yaml")
    lines = exc.value.lines()
    assert len(lines) == 1 and lines[0].startswith("s.yaml:7: objects.1.at: 'b' overlaps 'a' on 't'")
