"""The world file format: a floor plan, labelled ground, receptacles, objects, people, scene changes.

A world is a YAML mapping validated into `WorldSpec`. Errors come out as one `WorldSpecError`
whose lines read `file:line: field.path: message`; line numbers come from the YAML node marks.

Frames: the world frame is `map` (x, y on the floor, z up, metres). Poses in the file are planar
`[x, y, yaw]` (yaw in degrees, because people write files); objects sit on a receptacle's top at an
offset `at: [dx, dy]` in the receptacle's frame, or at an absolute `pose`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Literal, Sequence

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from drivers import b1_model
from sim.geom_spec import RGBA, Category, GeomSpec, Strict, Vec3
from sim.object_library import TEMPLATES, footprint_radius

GroundLabel = Literal["floor", "lawn", "road", "carpet", "tile", "sidewalk"]
ReceptacleKind = Literal["table", "counter", "shelf", "desk", "cart", "car_trunk", "cabinet", "bench"]

Vec2 = tuple[float, float]


class Doorway(Strict):
    """A gap in a wall: its centre `at` metres from the wall's `start`, `width` metres wide."""

    at: float = Field(gt=0)
    width: float = Field(gt=0.3, le=5.0)


class Wall(Strict):
    """A straight wall from `start` to `end` (m), standing on the floor."""

    start: Vec2
    end: Vec2
    thickness: float = Field(default=0.1, gt=0, le=1.0)
    height: float = Field(default=2.4, gt=0, le=5.0)
    doorways: tuple[Doorway, ...] = ()
    rgba: RGBA = (0.85, 0.85, 0.8, 1.0)

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)

    @model_validator(mode="after")
    def _doorways_fit(self) -> "Wall":
        if self.length < 1e-3:
            raise ValueError("wall has zero length (start == end)")
        spans = sorted((d.at - d.width / 2, d.at + d.width / 2) for d in self.doorways)
        for lo, hi in spans:
            if lo < 0 or hi > self.length + 1e-9:
                raise ValueError(f"doorway [{lo:.2f}, {hi:.2f}] m lies outside the wall (length {self.length:.2f} m)")
        for (_, hi), (lo, _) in zip(spans, spans[1:]):
            if lo < hi:
                raise ValueError("doorways overlap")
        return self


class Region(Strict):
    """A labelled axis-aligned patch of ground, `min`..`max` (m). Later regions paint over earlier."""

    label: GroundLabel
    min: Vec2
    max: Vec2
    rgba: RGBA | None = None

    @model_validator(mode="after")
    def _ordered(self) -> "Region":
        if not (self.max[0] > self.min[0] and self.max[1] > self.min[1]):
            raise ValueError(f"max {self.max} must exceed min {self.min} on both axes")
        return self

    @property
    def area(self) -> float:
        return (self.max[0] - self.min[0]) * (self.max[1] - self.min[1])

    def contains(self, x: float, y: float) -> bool:
        return self.min[0] <= x <= self.max[0] and self.min[1] <= y <= self.max[1]


class Receptacle(Strict):
    """Furniture things rest on. `size` = (length along its x, depth along its y, top height), m."""

    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    kind: ReceptacleKind
    label: str = Field(min_length=1, description="what a person calls it, e.g. 'kitchen counter'")
    pose: Vec3 = Field(description="x m, y m, yaw deg of the centre on the floor")
    size: Vec3
    rgba: RGBA = (0.55, 0.4, 0.28, 1.0)

    @field_validator("size")
    @classmethod
    def _size_positive(cls, v: Vec3) -> Vec3:
        if min(v) <= 0:
            raise ValueError("all of length, depth, height must be > 0")
        if v[2] > 2.0:
            raise ValueError(f"top height {v[2]} m is above 2 m")
        return v


class ObjectSpec(Strict):
    """A movable object: a `template` from the library (sim/object_library.py) or explicit `geoms`.

    Placed on receptacle `on` at offset `at` (m, receptacle frame) or at absolute `pose`
    (x, y, yaw deg; resting on the floor). `appear_at` (s) makes it a scene change: it is out of
    the world until then.
    """

    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    label: str | None = Field(default=None, description="object label; defaults to the template's")
    names: tuple[str, ...] = Field(default=(), description="other names people use for it, e.g. 'cup' for a mug")
    category: Category | None = None
    template: str | None = None
    scale: float = Field(default=1.0, gt=0.2, le=5.0)
    rgba: RGBA | None = None
    geoms: tuple[GeomSpec, ...] = ()
    on: str | None = None
    at: Vec2 = (0.0, 0.0)
    yaw: float = 0.0
    pose: Vec3 | None = None
    mass: float | None = Field(default=None, gt=0, le=20, description="kg; defaults to the template's")
    appear_at: float | None = Field(default=None, ge=0)

    @model_validator(mode="after")
    def _one_shape_one_place(self) -> "ObjectSpec":
        if (self.template is None) == (not self.geoms):
            raise ValueError("give exactly one of 'template' or 'geoms'")
        if self.geoms and self.label is None:
            raise ValueError("an object made of explicit 'geoms' needs a 'label'")
        if (self.on is None) == (self.pose is None):
            raise ValueError("give exactly one of 'on' (a receptacle name) or 'pose'")
        return self


class Person(Strict):
    """Someone walking through `waypoints` (m) at `speed` (m/s), starting at `start_time` (s)."""

    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    waypoints: tuple[Vec2, ...] = Field(min_length=1)
    speed: float = Field(default=0.8, gt=0, le=3.0)
    start_time: float = Field(default=0.0, ge=0)
    loop: bool = False
    height: float = Field(default=1.7, gt=0.5, le=2.3)
    radius: float = Field(default=0.22, gt=0.05, le=0.6)


class WorldSpec(Strict):
    """A whole world. `bounds` (min, max) is the floor plan's extent, m; `area_m2` is derived."""

    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    description: str = ""
    outdoor: bool = False
    bounds: tuple[Vec2, Vec2]
    walls: tuple[Wall, ...] = ()
    regions: tuple[Region, ...] = ()
    receptacles: tuple[Receptacle, ...] = ()
    objects: tuple[ObjectSpec, ...] = ()
    people: tuple[Person, ...] = ()
    robot_start: Vec3 = Field(default=(0.0, 0.0, 0.0), description="x m, y m, yaw deg")

    @model_validator(mode="after")
    def _bounds_ordered(self) -> "WorldSpec":
        (x0, y0), (x1, y1) = self.bounds
        if not (x1 > x0 and y1 > y0):
            raise ValueError("bounds must be [[xmin, ymin], [xmax, ymax]] with max > min")
        return self

    @property
    def area_m2(self) -> float:
        (x0, y0), (x1, y1) = self.bounds
        return (x1 - x0) * (y1 - y0)

    def receptacle(self, name: str) -> Receptacle:
        for r in self.receptacles:
            if r.name == name:
                return r
        raise KeyError(name)

    def ground_label(self, x: float, y: float) -> str:
        """The label of the ground at (x, y): the last region containing it, else 'floor'."""
        label = "floor"
        for region in self.regions:
            if region.contains(x, y):
                label = region.label
        return label


PERSON_MARGIN = 2.0  # m a person's waypoint may lie outside the bounds


class WorldSpecError(ValueError):
    """A world file that does not validate. `errors` holds (line or None, field path, message)."""

    def __init__(self, source: str, errors: Sequence[tuple[int | None, str, str]]) -> None:
        self.source = source
        self.errors = list(errors)
        super().__init__("\n".join(self.lines()))

    def lines(self) -> list[str]:
        out = []
        for line, path, message in self.errors:
            where = f"{self.source}:{line}" if line is not None else self.source
            out.append(f"{where}: {path}: {message}" if path else f"{where}: {message}")
        return out


# --- loading -------------------------------------------------------------------------------


def _node_at(node: yaml.Node | None, loc: Sequence[Any]) -> yaml.Node | None:
    """The deepest YAML node reachable along a pydantic error location."""
    best = node
    for key in loc:
        if isinstance(node, yaml.MappingNode):
            nxt = next((v for k, v in node.value if k.value == key), None)
            if nxt is None:
                # An unknown key: point at the key itself.
                nxt = next((k for k, _ in node.value if k.value == key), None)
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            nxt = node.value[key]
        else:
            nxt = None
        if nxt is None:
            break
        node = best = nxt
    return best


def _line(root: yaml.Node | None, loc: Sequence[Any]) -> int | None:
    node = _node_at(root, loc)
    return node.start_mark.line + 1 if node is not None else None


def _path(loc: Sequence[Any]) -> str:
    return ".".join(str(p) for p in loc)


ROBOT_FOOTPRINT = b1_model.BODY_SIZE[:2]  # m, the B1 body's length and width (drivers.b1_model)


def footprint(cx: float, cy: float, length: float, width: float, yaw: float) -> list[tuple[float, float]]:
    c, s = math.cos(yaw), math.sin(yaw)
    return [
        (cx + c * dx - s * dy, cy + s * dx + c * dy)
        for dx, dy in (
            (-length / 2, -width / 2),
            (length / 2, -width / 2),
            (length / 2, width / 2),
            (-length / 2, width / 2),
        )
    ]


def rectangles_overlap(a: list[tuple[float, float]], b: list[tuple[float, float]], margin: float = 1e-3) -> bool:
    """Separating-axis test for two convex quadrilaterals (corner lists), shrunk by `margin` m."""
    for poly in (a, b):
        for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1]):
            nx, ny = y0 - y1, x1 - x0
            norm = math.hypot(nx, ny)
            nx, ny = nx / norm, ny / norm
            pa = [nx * x + ny * y for x, y in a]
            pb = [nx * x + ny * y for x, y in b]
            if max(pa) < min(pb) + margin or max(pb) < min(pa) + margin:
                return False
    return True


def wall_pieces(wall: Wall) -> list[list[tuple[float, float]]]:
    (x0, y0), (x1, y1) = wall.start, wall.end
    length = wall.length
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    yaw = math.atan2(uy, ux)
    pieces, s = [], 0.0
    for lo, hi in sorted((d.at - d.width / 2, d.at + d.width / 2) for d in wall.doorways) + [(length, length)]:
        if lo - s > 1e-3:
            mid = (s + lo) / 2
            pieces.append(footprint(x0 + ux * mid, y0 + uy * mid, lo - s, wall.thickness, yaw))
        s = hi
    return pieces


def _cross_check(spec: WorldSpec) -> list[tuple[tuple[Any, ...], str]]:
    """Checks across entries that a field validator cannot see: names, references, placement."""
    problems: list[tuple[tuple[Any, ...], str]] = []
    (x0, y0), (x1, y1) = spec.bounds

    def inside(x: float, y: float) -> bool:
        return x0 - 1e-6 <= x <= x1 + 1e-6 and y0 - 1e-6 <= y <= y1 + 1e-6

    seen: dict[str, tuple[Any, ...]] = {}
    for group in ("receptacles", "objects", "people"):
        for i, item in enumerate(getattr(spec, group)):
            if item.name in seen:
                problems.append(((group, i, "name"), f"name '{item.name}' is already used at {_path(seen[item.name])}"))
            else:
                seen[item.name] = (group, i, "name")
    names = {r.name for r in spec.receptacles}
    for i, r in enumerate(spec.receptacles):
        if not inside(r.pose[0], r.pose[1]):
            problems.append((("receptacles", i, "pose"), f"({r.pose[0]}, {r.pose[1]}) is outside the bounds"))
    for i, o in enumerate(spec.objects):
        if o.template is not None and o.template not in TEMPLATES:
            problems.append(
                (
                    (("objects", i, "template")),
                    f"unknown template '{o.template}' (known: {', '.join(sorted(TEMPLATES))})",
                )
            )
        if o.on is not None:
            if o.on not in names:
                problems.append((("objects", i, "on"), f"no receptacle named '{o.on}'"))
            else:
                r = spec.receptacle(o.on)
                if abs(o.at[0]) > r.size[0] / 2 or abs(o.at[1]) > r.size[1] / 2:
                    problems.append(
                        (
                            ("objects", i, "at"),
                            f"offset {o.at} is off the top of '{r.name}' (size {r.size[0]} x {r.size[1]} m)",
                        )
                    )
        if o.pose is not None and not inside(o.pose[0], o.pose[1]):
            problems.append((("objects", i, "pose"), f"({o.pose[0]}, {o.pose[1]}) is outside the bounds"))
    # Objects on the same top must not start inside each other (physics would throw them apart).
    known = [
        (i, o, footprint_radius(o))
        for i, o in enumerate(spec.objects)
        if o.on is not None and (o.template is None or o.template in TEMPLATES)
    ]
    for k, (i, a, ra) in enumerate(known):
        for j, b, rb in known[:k]:
            if a.on == b.on and math.dist(a.at, b.at) < ra + rb and (a.appear_at or 0) == (b.appear_at or 0):
                problems.append(
                    (
                        ("objects", i, "at"),
                        f"'{a.name}' overlaps '{b.name}' on '{a.on}' ({math.dist(a.at, b.at):.3f} m apart, need {ra + rb:.3f})",
                    )
                )
    for i, p in enumerate(spec.people):
        for j, w in enumerate(p.waypoints):
            # People may come from (or leave to) just outside the floor plan, through a door.
            if not (
                x0 - PERSON_MARGIN <= w[0] <= x1 + PERSON_MARGIN and y0 - PERSON_MARGIN <= w[1] <= y1 + PERSON_MARGIN
            ):
                problems.append(
                    (("people", i, "waypoints", j), f"waypoint {w} is more than {PERSON_MARGIN} m outside the bounds")
                )
    if not inside(spec.robot_start[0], spec.robot_start[1]):
        problems.append((("robot_start",), "the robot starts outside the bounds"))
    feet = [footprint(r.pose[0], r.pose[1], r.size[0], r.size[1], math.radians(r.pose[2])) for r in spec.receptacles]
    for i in range(len(feet)):
        for j in range(i):
            if rectangles_overlap(feet[i], feet[j]):
                problems.append(
                    (("receptacles", i, "pose"), f"'{spec.receptacles[i].name}' overlaps '{spec.receptacles[j].name}'")
                )
    rx, ry, ryaw = spec.robot_start
    robot = footprint(rx, ry, *ROBOT_FOOTPRINT, math.radians(ryaw))
    for r, foot in zip(spec.receptacles, feet):
        if rectangles_overlap(robot, foot):
            problems.append((("robot_start",), f"the robot's body (1.0 x 0.5 m) starts inside '{r.name}'"))
    for i, wall in enumerate(spec.walls):
        if any(rectangles_overlap(robot, piece) for piece in wall_pieces(wall)):
            problems.append((("robot_start",), f"the robot's body (1.0 x 0.5 m) starts inside walls.{i}"))
    return problems


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 booleans: only true/false, so a key like `on:` stays a string."""


_Loader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)


def parse_world(text: str, source: str = "<string>") -> WorldSpec:
    """Validate YAML text into a WorldSpec; raise WorldSpecError with file:line: field: message."""
    try:
        root = yaml.compose(text, Loader=_Loader)
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise WorldSpecError(source, [(line, "", f"not valid YAML: {getattr(exc, 'problem', exc)}")]) from None
    if not isinstance(data, dict):
        raise WorldSpecError(source, [(1, "", "a world file is a YAML mapping (name, bounds, walls, ...)")])
    try:
        spec = WorldSpec.model_validate(data)
    except ValidationError as exc:
        errors = []
        for err in exc.errors():
            loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
            errors.append((_line(root, loc), _path(loc), err["msg"]))
        raise WorldSpecError(source, errors) from None
    problems = _cross_check(spec)
    if problems:
        raise WorldSpecError(source, [(_line(root, loc), _path(loc), msg) for loc, msg in problems])
    return spec


def check_world(spec: WorldSpec, source: str = "<generated>") -> WorldSpec:
    """Run the cross-entry checks on a spec built in code (no lines to point at)."""
    problems = _cross_check(spec)
    if problems:
        raise WorldSpecError(source, [(None, _path(loc), msg) for loc, msg in problems])
    return spec


def load_world_file(path: str | Path) -> WorldSpec:
    """Read and validate one world file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise WorldSpecError(str(p), [(None, "", f"cannot read: {exc.strerror}")]) from None
    return parse_world(text, source=str(p))
