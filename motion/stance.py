"""The stance: how high the B1 holds its body while the Z1 works at a point.

The Z1 sits on the body's top (its shoulder 0.70 m above the floor at the nominal 0.58 m stand),
and its wrist's pitch limit (1.52 rad) ends a top-down approach close to the body when the work
point is far above or below the shoulder: a standing B1 reaches a table top 0.87 m high only
0.60 m ahead of its centre, and one at 0.95 m not at all, while facing a table stops its centre
0.55 m from the edge. The B1's force-stand takes a body height of +-0.16 m (HighCmd bodyHeight),
so the arm's reach is the whole body's: raised, the same top is reached 0.74 m ahead and the
0.95 m one 0.70 m ahead; lowered, a 0.35 m low table becomes reachable at all.

`body_height_for(z)` is the one place that decides it. Every reach check that imagines the arm at
work (standoff selection, `MotionPlanners.reachable`) assumes this stance, and the skills
stand at it (`skills.actions.Stand`) before they plan arm motion from the reported height.
"""

from __future__ import annotations

from drivers import b1_model

BODY_HEIGHT_RANGE = b1_model.BODY_HEIGHT_RANGE
"""m from the nominal standing height: what the B1's force-stand accepts."""

STANCES: tuple[tuple[float, float], ...] = (
    (0.475, -0.16),
    (0.575, -0.08),
    (0.675, 0.0),
    (0.775, 0.08),
)
"""(below this work height, m above the floor; body height, m from nominal), in order; higher
points get the tallest stance. Measured with `motion.ik.reach` (8 seeds) at work heights 0.30 to
0.85 m every 5 cm, straight ahead, for each body height -0.16, -0.08, 0, 0.08, 0.16 m: the
farthest reach ahead of the body's centre top-down, then pitched 0.8 rad down. Each height takes
the stance that reaches farthest (the least raised or lowered on a tie); the bands' edges are
midway between measured heights. Top-down, 0.76 m is the arm's most at any stance."""

TALLEST = BODY_HEIGHT_RANGE[1]


OBJECT_WORK_RISE = 0.10
"""m: the arm works at an object from above its centroid: the pre-grasp lies about 0.12 m over
a top-down grasp point (the finger tips 8 cm clear of the part) and the wrist views higher
still, and the higher end is where a raised arm runs out of reach first."""


def object_body_height(centroid_z: float) -> float:
    """The stance for working at an object whose centroid is at map height `centroid_z` (m):
    that of the point `OBJECT_WORK_RISE` above it (wrist views, part query and grasp alike)."""
    return body_height_for(centroid_z + OBJECT_WORK_RISE)


def stances_to_try(current: float, centroid_z: float) -> tuple[float, ...]:
    """Body heights (m from nominal) to check an arm's work at an object from, least motion
    first: where the body is, the object's stance, then midway (on the 0.08 m steps). The table
    above holds for top-down and steep approaches; a side approach near the work height wants
    the body low, so the stance is where the arm goes when the nearer heights do not reach."""
    wanted = object_body_height(centroid_z)
    middle = round((current + wanted) / 2 / 0.08) * 0.08
    return tuple(dict.fromkeys(round(h, 3) + 0.0 for h in (current, wanted, middle)))  # + 0.0: no -0.0


def body_height_for(z: float) -> float:
    """Body height (m from the nominal stand) for the arm to work at map height `z` (m)."""
    for below, height in STANCES:
        if z < below:
            return height
    return TALLEST


def base_height_for(z: float) -> float:
    """Height of `base_link` above the floor (m) in the stance for work at height `z` (m)."""
    return b1_model.STAND_HEIGHT + body_height_for(z)
