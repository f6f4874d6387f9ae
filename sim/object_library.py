"""Object templates: everyday things built from MuJoCo primitives, each geom labelled with its part.

Frames: the object's origin is its bottom centre, z up; a tool lies along x. Sizes are metres.
The Z1's jaws open 68 mm at the TCP; docs/sim.md lists which templates have a part they pinch.

Names: besides its label, each template lists the other names people use for the thing
(`names`: a mug is also a cup) and for its parts (`PART_NAMES`: a tool's grip is also its
handle). The simulator's judge matches a task's words against these, never against a text
model; the benchmark draws its paraphrased queries from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

from sim.geom_spec import RGBA, Category, GeomSpec

if TYPE_CHECKING:  # a type only: the world format imports this library to check template names
    from sim.world_spec import ObjectSpec


@dataclass(frozen=True)
class Template:
    """A named recipe. `geoms` are at scale 1; `mass` kg; `category` as in the paper's object sets."""

    label: str
    category: Category
    mass: float
    geoms: tuple[GeomSpec, ...]
    names: tuple[str, ...] = ()


PART_NAMES: dict[str, tuple[str, ...]] = {
    # What people call a part besides its label (the labels the templates below use).
    "grip": ("handle",),
    "bar": ("handle", "push bar", "handlebar"),
    "shank": ("shaft",),
    "bristles": ("head",),
    "blade": ("head",),
}
"""Part label -> other names for it; a world file's geom adds its own with `part_names`."""


def _g(
    type_: str, size: tuple[float, ...], part: str, pos=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), rgba: RGBA | None = None
) -> GeomSpec:
    return GeomSpec(type=type_, size=size, part=part, pos=pos, euler=euler, rgba=rgba)


_LYING = (0.0, 90.0, 0.0)  # a cylinder's axis turned from z to x


def _mug(r: float = 0.038, h: float = 0.095) -> tuple[GeomSpec, ...]:
    # Handle: a vertical bar held off the body by two short arms (a 2.4 cm gap to close around).
    return (
        _g("cylinder", (r, h / 2), "body", (0, 0, h / 2)),
        _g("box", (0.006, 0.008, 0.03), "handle", (r + 0.03, 0, h / 2), rgba=None),
        _g("box", (0.016, 0.008, 0.005), "handle", (r + 0.014, 0, h / 2 + 0.027)),
        _g("box", (0.016, 0.008, 0.005), "handle", (r + 0.014, 0, h / 2 - 0.027)),
    )


def _tool(grip_len: float, grip_r: float, head: tuple[GeomSpec, ...]) -> tuple[GeomSpec, ...]:
    return (_g("cylinder", (grip_r, grip_len / 2), "grip", (-grip_len / 2, 0, grip_r), _LYING),) + head


def _cart(length: float = 0.2, width: float = 0.14) -> tuple[GeomSpec, ...]:
    # A toy trolley: basket on four wheels, a push bar across the back on two posts.
    wheel_r = 0.015
    basket_h = 0.07
    z0 = 2 * wheel_r
    bar_z = z0 + basket_h + 0.06
    geoms = [_g("box", (length / 2, width / 2, basket_h / 2), "basket", (0, 0, z0 + basket_h / 2))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            geoms.append(
                _g(
                    "cylinder",
                    (wheel_r, 0.006),
                    "wheel",
                    (sx * (length / 2 - 0.02), sy * (width / 2 - 0.01), wheel_r),
                    (90, 0, 0),
                )
            )
    for sy in (-1, 1):
        geoms.append(
            _g(
                "cylinder",
                (0.005, (bar_z - z0 - basket_h) / 2 + 0.005),
                "frame",
                (-length / 2 - 0.01, sy * (width / 2 - 0.01), (bar_z + z0 + basket_h) / 2),
            )
        )
    geoms.append(_g("cylinder", (0.01, width / 2), "bar", (-length / 2 - 0.01, 0, bar_z), (90, 0, 0)))
    return tuple(geoms)


def _bowl(r: float = 0.06, h: float = 0.055, staves: int = 10) -> tuple[GeomSpec, ...]:
    # A hollow bowl from primitives: a foot and thin staves round the rim (graspable 6 mm wall).
    width = 2 * r * math.tan(math.pi / staves) / 2 + 0.002
    geoms = [_g("cylinder", (r * 0.7, 0.006), "bowl", (0, 0, 0.006))]
    for k in range(staves):
        a = 2 * math.pi * k / staves
        geoms.append(
            _g("box", (0.003, width, h / 2), "bowl", (r * math.cos(a), r * math.sin(a), h / 2), (0, 0, math.degrees(a)))
        )
    return tuple(geoms)


def _whole(*geoms: GeomSpec) -> tuple[GeomSpec, ...]:
    return geoms


TEMPLATES: dict[str, Template] = {
    # culinary
    "mug": Template("mug", "culinary", 0.25, _mug(), names=("cup", "coffee mug", "coffee cup")),
    "tall_mug": Template("mug", "culinary", 0.28, _mug(0.035, 0.11), names=("cup", "coffee mug", "tall mug")),
    "wide_mug": Template("mug", "culinary", 0.3, _mug(0.043, 0.085), names=("cup", "coffee mug", "wide mug")),
    "espresso_cup": Template("mug", "culinary", 0.15, _mug(0.03, 0.065), names=("cup", "espresso cup", "small cup")),
    "can": Template(
        "soda can",
        "culinary",
        0.35,
        _whole(_g("cylinder", (0.033, 0.061), "can", (0, 0, 0.061))),
        names=("can", "soda", "drink can"),
    ),
    "bottle": Template(
        "water bottle",
        "culinary",
        0.4,
        _whole(
            _g("cylinder", (0.032, 0.08), "bottle", (0, 0, 0.08)),
            _g("cylinder", (0.014, 0.025), "bottle", (0, 0, 0.185)),
        ),
        names=("bottle", "plastic bottle"),
    ),
    "bowl": Template("bowl", "culinary", 0.3, _bowl(), names=("dish", "cereal bowl")),
    "apple": Template("apple", "culinary", 0.18, _whole(_g("sphere", (0.034,), "apple", (0, 0, 0.034)))),
    "banana": Template(
        "banana", "culinary", 0.12, _whole(_g("capsule", (0.018, 0.07), "banana", (0, 0, 0.018), _LYING))
    ),
    "spatula": Template(
        "spatula",
        "culinary",
        0.1,
        _tool(0.12, 0.012, (_g("box", (0.05, 0.035, 0.003), "blade", (0.05, 0, 0.006)),)),
        names=("turner", "kitchen spatula"),
    ),
    # office
    "stapler": Template(
        "stapler",
        "office",
        0.3,
        _whole(_g("box", (0.075, 0.02, 0.025), "stapler", (0, 0, 0.025))),
        names=("desk stapler",),
    ),
    "marker": Template(
        "marker",
        "office",
        0.02,
        _whole(_g("capsule", (0.01, 0.06), "marker", (0, 0, 0.01), _LYING)),
        names=("marker pen", "felt pen"),
    ),
    "tape": Template(
        "tape roll",
        "office",
        0.1,
        _whole(_g("cylinder", (0.035, 0.025), "tape", (0, 0, 0.025))),
        names=("roll of tape", "sticky tape"),
    ),
    "notebook": Template(
        "notebook",
        "office",
        0.3,
        _whole(_g("box", (0.1, 0.075, 0.01), "notebook", (0, 0, 0.01))),
        names=("notepad", "exercise book"),
    ),
    "computer_mouse": Template(
        "computer mouse",
        "office",
        0.1,
        _whole(_g("ellipsoid", (0.055, 0.03, 0.02), "mouse", (0, 0, 0.02))),
        names=("mouse",),
    ),
    "glue_stick": Template(
        "glue stick", "office", 0.05, _whole(_g("cylinder", (0.013, 0.05), "glue stick", (0, 0, 0.05))), names=("glue",)
    ),
    # misc
    "toy_block": Template(
        "toy block",
        "misc",
        0.1,
        _whole(_g("box", (0.025, 0.025, 0.025), "block", (0, 0, 0.025))),
        names=("block", "building block", "wooden block"),
    ),
    "ball": Template(
        "tennis ball", "misc", 0.06, _whole(_g("sphere", (0.033,), "ball", (0, 0, 0.033))), names=("ball",)
    ),
    "phone": Template(
        "phone",
        "misc",
        0.18,
        _whole(_g("box", (0.075, 0.036, 0.005), "phone", (0, 0, 0.005))),
        names=("mobile phone", "cell phone", "smartphone"),
    ),
    "remote": Template(
        "tv remote",
        "misc",
        0.12,
        _whole(_g("box", (0.09, 0.022, 0.011), "remote", (0, 0, 0.011))),
        names=("remote", "remote control"),
    ),
    "toy_car": Template(
        "toy car",
        "misc",
        0.15,
        _whole(
            _g("box", (0.06, 0.028, 0.015), "body", (0, 0, 0.025)),
            _g("box", (0.03, 0.024, 0.012), "body", (-0.005, 0, 0.05)),
        ),
        names=("model car", "little car"),
    ),
    "teddy_bear": Template(
        "teddy bear",
        "misc",
        0.15,
        _whole(
            _g("ellipsoid", (0.035, 0.03, 0.045), "body", (0, 0, 0.045)), _g("sphere", (0.028,), "head", (0, 0, 0.11))
        ),
        names=("teddy", "stuffed bear", "plush bear"),
    ),
    "sponge": Template(
        "sponge",
        "misc",
        0.03,
        _whole(_g("box", (0.05, 0.035, 0.015), "sponge", (0, 0, 0.015))),
        names=("kitchen sponge",),
    ),
    # tools with grips (the part-level set)
    "screwdriver": Template(
        "screwdriver",
        "tool",
        0.12,
        _tool(0.1, 0.014, (_g("cylinder", (0.004, 0.05), "shank", (0.05, 0, 0.014), _LYING),)),
    ),
    "hammer": Template(
        "hammer", "tool", 0.4, _tool(0.18, 0.014, (_g("box", (0.015, 0.05, 0.015), "head", (0.015, 0, 0.015)),))
    ),
    "wrench": Template(
        "wrench",
        "tool",
        0.2,
        _tool(
            0.12,
            0.01,
            (
                _g("box", (0.04, 0.012, 0.005), "shank", (0.04, 0, 0.01)),
                _g("box", (0.012, 0.025, 0.005), "jaw", (0.09, 0, 0.01)),
            ),
        ),
        names=("spanner",),
    ),
    "brush": Template(
        "brush",
        "tool",
        0.1,
        _tool(0.12, 0.012, (_g("box", (0.03, 0.025, 0.015), "bristles", (0.03, 0, 0.015)),)),
        names=("scrubbing brush",),
    ),
    # carts with bars (the part-level set)
    "cart": Template("cart", "cart", 0.3, _cart(), names=("trolley", "toy cart")),
    "long_cart": Template("cart", "cart", 0.35, _cart(0.24, 0.14), names=("trolley", "toy cart")),
    "narrow_cart": Template("cart", "cart", 0.25, _cart(0.18, 0.11), names=("trolley", "toy cart")),
    "wide_cart": Template("cart", "cart", 0.35, _cart(0.2, 0.17), names=("trolley", "toy cart")),
}


@dataclass(frozen=True)
class ResolvedObject:
    """An object's final shape: label, category, mass (kg) and geoms in its own frame, and the
    names people use for it (`names`, the label first) and for each of its parts."""

    name: str
    label: str
    category: Category
    mass: float
    geoms: tuple[GeomSpec, ...]
    names: tuple[str, ...] = ()
    part_names: dict[str, tuple[str, ...]] = field(default_factory=dict)


def _part_names(geoms: tuple[GeomSpec, ...]) -> dict[str, tuple[str, ...]]:
    """Part label -> its names: the label, the library's other names, the geoms' own."""
    out: dict[str, list[str]] = {}
    for g in geoms:
        names = out.setdefault(g.part, [g.part, *PART_NAMES.get(g.part, ())])
        names += [n for n in g.part_names if n not in names]
    return {part: tuple(names) for part, names in out.items()}


def _names(label: str, *more: tuple[str, ...]) -> tuple[str, ...]:
    out = [label]
    for group in more:
        out += [n for n in group if n not in out]
    return tuple(out)


def _scaled(g: GeomSpec, s: float, rgba: RGBA | None) -> GeomSpec:
    return g.model_copy(
        update={
            "size": tuple(v * s for v in g.size),
            "pos": tuple(v * s for v in g.pos),
            "rgba": g.rgba if g.rgba is not None else rgba,
        }
    )


def footprint_radius(obj: ObjectSpec) -> float:
    """A circle (m) round the object's origin that holds its shape seen from above (conservative)."""
    r = resolve(obj, lambda name: (0.0, 0.0, 0.0, 1.0))
    return max(math.hypot(g.pos[0], g.pos[1]) + max(g.size) for g in r.geoms)


def resolve(obj: ObjectSpec, default_rgba: Callable[[str], RGBA]) -> ResolvedObject:
    """Expand a template (scale, colour) or take the explicit geoms; every geom gets a colour."""
    if obj.template is not None:
        t = TEMPLATES[obj.template]
        rgba = obj.rgba or default_rgba(obj.name)
        geoms = tuple(_scaled(g, obj.scale, rgba) for g in t.geoms)
        label = obj.label or t.label
        # A relabelled template keeps the template's names only if it is still what they name.
        names = _names(label, obj.names, t.names if label == t.label else ())
        return ResolvedObject(
            obj.name,
            label,
            obj.category or t.category,
            obj.mass or t.mass * obj.scale**3,
            geoms,
            names,
            _part_names(geoms),
        )
    rgba = obj.rgba or default_rgba(obj.name)
    geoms = tuple(_scaled(g, obj.scale, rgba) for g in obj.geoms)
    label = obj.label or obj.name
    return ResolvedObject(
        obj.name, label, obj.category or "other", obj.mass or 0.2, geoms, _names(label, obj.names), _part_names(geoms)
    )
