"""Where worlds come from: the built-in files, a user's file, or a procedural world from a seed.

`load_world("kitchen")`, `load_world("path/to/world.yaml")`, `load_world("procedural:7")`.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np

from sim.object_library import TEMPLATES, footprint_radius
from sim.world_spec import (
    Doorway,
    ObjectSpec,
    Person,
    Receptacle,
    Region,
    Wall,
    WorldSpec,
    WorldSpecError,
    check_world,
    footprint,
    load_world_file,
    parse_world,
    rectangles_overlap,
    wall_pieces,
)

DEFAULT_WORLD = "kitchen"
BUILTIN_WORLDS = ("lab", "meeting_room", "kitchen", "office", "parking_lot")
PROCEDURAL_PREFIX = "procedural:"


def builtin_world_text(name: str) -> str:
    """The YAML text of a built-in world."""
    return resources.files("sim.worlds").joinpath(f"{name}.yaml").read_text()


def load_world(name_or_path: str) -> WorldSpec:
    """A built-in name, `procedural:SEED`, or a path to a YAML file."""
    if name_or_path in BUILTIN_WORLDS:
        return parse_world(builtin_world_text(name_or_path), source=f"sim/worlds/{name_or_path}.yaml")
    if name_or_path.startswith(PROCEDURAL_PREFIX):
        seed_text = name_or_path[len(PROCEDURAL_PREFIX) :]
        try:
            seed = int(seed_text)
        except ValueError:
            raise WorldSpecError(
                name_or_path, [(None, "", f"procedural seed must be an integer, got '{seed_text}'")]
            ) from None
        return procedural_world(seed)
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return load_world_file(path)
    raise WorldSpecError(
        name_or_path,
        [(None, "", f"unknown world (built-in: {', '.join(BUILTIN_WORLDS)}; or procedural:SEED, or a .yaml file)")],
    )


# --- procedural worlds ---------------------------------------------------------------------

_RECEPTACLE_KINDS = (
    # kind, label, (length, depth, height) ranges
    ("table", "table", ((1.0, 1.6), (0.6, 0.9), (0.68, 0.78))),
    ("counter", "counter", ((1.2, 2.4), (0.55, 0.65), (0.85, 0.92))),
    ("shelf", "shelf", ((0.8, 1.2), (0.35, 0.45), (0.5, 0.7))),
    ("desk", "desk", ((1.2, 1.6), (0.6, 0.75), (0.72, 0.76))),
    ("cart", "cart", ((0.7, 0.9), (0.45, 0.55), (0.75, 0.85))),
)
_OBJECT_TEMPLATES = tuple(sorted(TEMPLATES))
_BASE_CLEARANCE = 1.3  # m of free floor kept between furniture so the B1 (0.5 m wide) can pass


def _rgba(rng: np.random.Generator) -> tuple[float, float, float, float]:
    r, g, b = (float(v) for v in rng.uniform(0.1, 0.95, 3))
    return (round(r, 3), round(g, 3), round(b, 3), 1.0)


def procedural_world(seed: int, n_receptacles: int | None = None, n_objects: int | None = None) -> WorldSpec:
    """One or two rooms (a partition with a doorway) behind an outer door; receptacles on free
    floor, objects on them, maybe a walker.

    Placement is rejection sampling of receptacle footprints (with a clearance so the base can
    move between them, and clear of the walls); everything draws from one
    `numpy.random.Generator(seed)`, so the same seed gives the same world.
    """
    rng = np.random.default_rng(seed)
    w = float(round(rng.uniform(5.0, 9.0), 2))
    h = float(round(rng.uniform(4.0, 7.0), 2))
    door_wall = int(rng.integers(4))
    corners = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)]
    walls = []
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        length = math.dist(a, b)
        doors = (Doorway(at=round(float(rng.uniform(1.0, length - 1.0)), 2), width=1.0),) if i == door_wall else ()
        walls.append(Wall(start=a, end=b, doorways=doors))
    partition_x = None
    if w > 6.0 and rng.random() < 0.5:
        partition_x = round(float(rng.uniform(0.4, 0.6) * w), 2)
        walls.append(
            Wall(
                start=(partition_x, 0.0),
                end=(partition_x, h),
                doorways=(Doorway(at=round(float(rng.uniform(1.0, h - 1.0)), 2), width=1.0),),
            )
        )
    regions = [Region(label="floor", min=(0.0, 0.0), max=(w, h))]
    if rng.random() < 0.6:
        cx, cy = rng.uniform(1, w - 1), rng.uniform(1, h - 1)
        regions.append(
            Region(
                label="carpet",
                min=(round(cx - 0.9, 2), round(cy - 0.7, 2)),
                max=(round(cx + 0.9, 2), round(cy + 0.7, 2)),
            )
        )

    robot_x = w / 2 if partition_x is None else partition_x / 2
    robot = (round(robot_x, 2), round(h / 2, 2), 0.0)
    pieces = [piece for wall in walls for piece in wall_pieces(wall)]
    placed: list[tuple[float, float, float]] = [(robot[0], robot[1], 0.8)]  # (x, y, radius) kept free
    receptacles: list[Receptacle] = []
    want = n_receptacles or int(rng.integers(2, 5))
    for k in range(200):
        if len(receptacles) >= want:
            break
        kind, label, (lr, dr, hr) = _RECEPTACLE_KINDS[int(rng.integers(len(_RECEPTACLE_KINDS)))]
        size = tuple(round(float(rng.uniform(*r)), 2) for r in (lr, dr, hr))
        radius = math.hypot(size[0], size[1]) / 2
        x = round(float(rng.uniform(radius + 0.1, w - radius - 0.1)) if w > 2 * radius + 0.2 else w / 2, 2)
        y = round(float(rng.uniform(radius + 0.1, h - radius - 0.1)) if h > 2 * radius + 0.2 else h / 2, 2)
        if any(math.hypot(x - px, y - py) < radius + pr + _BASE_CLEARANCE * 0.5 for px, py, pr in placed):
            continue
        yaw = float(rng.choice([0.0, 90.0, 180.0, -90.0]))
        foot = footprint(x, y, size[0], size[1], math.radians(yaw))
        if any(rectangles_overlap(foot, piece, margin=-0.05) for piece in pieces):
            continue
        placed.append((x, y, radius))
        receptacles.append(
            Receptacle(
                name=f"{kind}_r{len(receptacles)}", kind=kind, label=label, pose=(x, y, yaw), size=size, rgba=_rgba(rng)
            )
        )

    objects: list[ObjectSpec] = []
    want_obj = n_objects or int(rng.integers(3, 8))
    for k in range(want_obj * 20):
        if len(objects) >= want_obj or not receptacles:
            break
        r = receptacles[int(rng.integers(len(receptacles)))]
        template = _OBJECT_TEMPLATES[int(rng.integers(len(_OBJECT_TEMPLATES)))]
        at = (
            round(float(rng.uniform(-0.35, 0.35) * r.size[0]), 3),
            round(float(rng.uniform(-0.25, 0.25) * r.size[1]), 3),
        )
        candidate = ObjectSpec(
            name=f"{template}_{len(objects)}",
            template=template,
            on=r.name,
            at=at,
            yaw=round(float(rng.uniform(-180, 180)), 1),
            rgba=_rgba(rng),
        )
        radius = footprint_radius(candidate)
        if any(o.on == r.name and math.dist(o.at, at) < radius + footprint_radius(o) + 0.02 for o in objects):
            continue
        objects.append(candidate)

    people = ()
    if rng.random() < 0.5:
        # Round the room along the walls, or from room to room through the partition's doorway
        # (people are kinematic: they pass through furniture, never through walls).
        m = 0.6
        if partition_x is None:
            path = ((m, m), (w - m, m), (w - m, h - m), (m, h - m))
        else:
            door = walls[-1].doorways[0].at
            there = ((m, m), (partition_x - m, door), (partition_x + m, door), (w - m, h - m))
            path = there + there[-2:0:-1]  # and back the same way
        start = round(float(rng.uniform(2, 10)), 1)
        people = (
            Person(
                name="walker",
                waypoints=tuple((round(x, 2), round(y, 2)) for x, y in path),
                speed=0.6,
                start_time=start,
                loop=True,
            ),
        )
    return check_world(
        WorldSpec(
            name=f"procedural_{seed}",
            description=f"procedural room {w} x {h} m from seed {seed}",
            bounds=((0.0, 0.0), (w, h)),
            walls=tuple(walls),
            regions=tuple(regions),
            receptacles=tuple(receptacles),
            objects=tuple(objects),
            people=people,
            robot_start=robot,
        ),
        source=f"procedural:{seed}",
    )


TWOROOM_PREFIX = "tworoom:"


def tworoom_world(seed: int) -> WorldSpec:
    """A held-out world type no training world has: two rooms side by side along y (a partition
    wall parallel to x with one doorway), walls 2.0-3.0 m high (training: 2.4 m), and furniture
    far from the training heights (0.5-0.92 m): low benches and coffee tables (0.30-0.45 m) and
    tall cabinets and shelves (1.10-1.60 m), a few objects on them. Seeded, deterministic.
    """
    rng = np.random.default_rng(10_000 + seed)
    w, h = round(float(rng.uniform(5.0, 7.5)), 2), round(float(rng.uniform(6.0, 8.0)), 2)
    wall_h = round(float(rng.uniform(2.0, 3.0)), 2)
    split = round(float(rng.uniform(0.4, 0.6) * h), 2)
    corners = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)]
    walls = [Wall(start=corners[i], end=corners[(i + 1) % 4], height=wall_h) for i in range(4)]
    door_at = round(float(rng.uniform(1.2, w - 1.2)), 2)
    walls.append(Wall(start=(0.0, split), end=(w, split), height=wall_h, doorways=(Doorway(at=door_at, width=1.0),)))
    kinds = (
        ("bench", "bench", (1.0, 1.6), (0.35, 0.45), (0.30, 0.40)),
        ("table", "coffee table", (0.8, 1.2), (0.5, 0.7), (0.35, 0.45)),
        ("cabinet", "tall cabinet", (0.6, 1.0), (0.4, 0.5), (1.10, 1.40)),
        ("shelf", "tall shelf", (0.8, 1.2), (0.3, 0.4), (1.30, 1.60)),
    )
    receptacles = []
    for room, (y0, y1) in enumerate(((0.0, split), (split, h))):
        for j, side in enumerate((0.15, 0.85)):  # one low and one tall piece per room, against the x walls
            kind, label, lr, dr, hr = kinds[(2 * j + room + seed) % 4]
            size = tuple(round(float(rng.uniform(*r)), 2) for r in (lr, dr, hr))
            x = round(
                side * w + (size[1] / 2 + 0.15 - side * w if side < 0.5 else w - size[1] / 2 - 0.15 - side * w), 2
            )
            y = round(float(rng.uniform(y0 + size[0] / 2 + 0.3, y1 - size[0] / 2 - 0.3)), 2)
            receptacles.append(
                Receptacle(
                    name=f"{kind}_{room}_{j}",
                    kind=kind,
                    label=label,
                    pose=(x, y, 90.0),
                    size=size,
                    rgba=tuple(round(float(v), 3) for v in rng.uniform(0.1, 0.95, 3)) + (1.0,),
                )
            )
    objects = []
    for i, r in enumerate(receptacles):
        template = _OBJECT_TEMPLATES[int(rng.integers(len(_OBJECT_TEMPLATES)))]
        objects.append(
            ObjectSpec(
                name=f"{template}_{i}",
                template=template,
                on=r.name,
                at=(round(float(rng.uniform(-0.2, 0.2) * r.size[0]), 3), 0.0),
                yaw=round(float(rng.uniform(-180, 180)), 1),
            )
        )
    return check_world(
        WorldSpec(
            name=f"tworoom_{seed}",
            description=f"two rooms {w} x {h} m, partition at y = {split} m, walls {wall_h} m",
            bounds=((0.0, 0.0), (w, h)),
            walls=tuple(walls),
            regions=(Region(label="floor", min=(0.0, 0.0), max=(w, h)),),
            receptacles=tuple(receptacles),
            objects=tuple(objects),
            robot_start=(round(w / 2, 2), round(split / 2, 2), 0.0),
        ),
        source=f"{TWOROOM_PREFIX}{seed}",
    )
