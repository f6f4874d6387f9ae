"""The mission model: what a mission file (or a parsed natural-language task) says to do.

Stable keys (DESIGN.md, read by code outside the project): `name`, `world`, `perception`, and
either `task` (text) or `steps`, a list of one-key mappings in order:

    explore         until (texts to see), timeout (s)
    navigate_to     target (receptacle text), avoid (texts to keep off)
    search_object   object (text), within (receptacle text)
    wrist_multiview views (number of wrist-camera poses)
    part_query      part (text)
    grasp           method (open_push_close)

Every step also takes `retries` and `timeout` (overriding the mission-wide `retries` and
`timeouts`) and `negatives` where it queries perception. `perception` is the perception
service's configuration (`perception.config.PerceptionConfig`; `perception: geff` is short
for `{backend: geff}`). Times are seconds of the run's clock
(simulated time in simulation).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator

# The mission's `perception:` mapping is the perception service's own configuration.
from perception.config import PerceptionConfig

STEP_NAMES = ("explore", "navigate_to", "search_object", "wrist_multiview", "part_query", "grasp")

Text = Annotated[str, Field(min_length=1, max_length=200, pattern=r"\S")]


def _texts(value: Any) -> Any:
    """A single text where a list is expected becomes a one-item list."""
    return [value] if isinstance(value, str) else value


class _Strict(BaseModel):
    # allow_inf_nan=False: NaN and inf are refused as such ("should be a finite number"), not
    # by a range check that NaN fails with a misleading bound. strict: `retries: true` or
    # `timeout: "10"` is an error, not 1 or 10.0 (and the JSON Schema says the same,
    # executive.mission_schema).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


#: Shortest budget a step or mission may have, s: less than a tick is not a budget.
MIN_TIMEOUT_S = 0.1


class StepParams(_Strict):
    """Keys every step accepts."""

    retries: int | None = Field(None, ge=0, le=20, description="extra attempts after a failure")
    timeout: float | None = Field(None, ge=MIN_TIMEOUT_S, le=86_400, description="budget per attempt, s")


class ExploreParams(StepParams):
    """Frontier exploration until every text in `until` has been seen; `timeout` is its budget, s."""

    until: list[Text] = Field(default_factory=list, max_length=16,
                              description="texts that must be located before exploring stops")
    negatives: list[Text] = Field(default_factory=list, max_length=16)

    _until = field_validator("until", "negatives", mode="before")(_texts)


class NavigateToParams(StepParams):
    """Go to a standoff pose facing the receptacle `target`, keeping off `avoid` regions."""

    target: Text
    avoid: list[Text] = Field(default_factory=list, max_length=16)
    negatives: list[Text] = Field(default_factory=list, max_length=16)

    _avoid = field_validator("avoid", "negatives", mode="before")(_texts)


class SearchObjectParams(StepParams):
    """Locate `object` on or near the receptacle `within`."""

    object: Text
    within: Text | None = None
    negatives: list[Text] = Field(default_factory=list, max_length=16)

    _negatives = field_validator("negatives", mode="before")(_texts)


class WristMultiviewParams(StepParams):
    """View the located object with the wrist camera from `views` poses."""

    views: int = Field(3, ge=1, le=12)


class PartQueryParams(StepParams):
    """Conditional part query on the located object's points; picks the grasp point."""

    part: Text
    negatives: list[Text] = Field(default_factory=list, max_length=16)

    _negatives = field_validator("negatives", mode="before")(_texts)


class GraspParams(StepParams):
    """Grasp what the previous steps located (the part if any, else the object)."""

    method: Literal["open_push_close"] = "open_push_close"


class ExploreStep(_Strict):
    explore: ExploreParams = Field(default_factory=ExploreParams)


class NavigateToStep(_Strict):
    navigate_to: NavigateToParams


class SearchObjectStep(_Strict):
    search_object: SearchObjectParams


class WristMultiviewStep(_Strict):
    wrist_multiview: WristMultiviewParams = Field(default_factory=WristMultiviewParams)


class PartQueryStep(_Strict):
    part_query: PartQueryParams


class GraspStep(_Strict):
    grasp: GraspParams = Field(default_factory=GraspParams)


def _step_tag(value: Any) -> str | None:
    if isinstance(value, dict) and len(value) == 1:
        key = next(iter(value))
        return key if key in STEP_NAMES else None
    if isinstance(value, BaseModel):
        return next(iter(type(value).model_fields))
    return None


Step = Annotated[
    Union[
        Annotated[ExploreStep, Tag("explore")],
        Annotated[NavigateToStep, Tag("navigate_to")],
        Annotated[SearchObjectStep, Tag("search_object")],
        Annotated[WristMultiviewStep, Tag("wrist_multiview")],
        Annotated[PartQueryStep, Tag("part_query")],
        Annotated[GraspStep, Tag("grasp")],
    ],
    Discriminator(
        _step_tag,
        custom_error_type="unknown_step",
        custom_error_message="a step is a one-key mapping whose key is one of: " + ", ".join(STEP_NAMES),
    ),
]


def step_name(step: BaseModel) -> str:
    """The step's kind, e.g. 'navigate_to'."""
    return next(iter(type(step).model_fields))


def step_params(step: BaseModel) -> StepParams:
    """The step's parameters model."""
    return getattr(step, step_name(step))


class StartPose(_Strict):
    """Initial base pose in the world's `map` frame (m, m, degrees); the world's default when absent.

    Degrees, like every angle a user types (world files, `--pose`, `--arm`, robot files' `rpy_deg`)."""

    x: float = Field(ge=-1000, le=1000, description="m, map frame")
    y: float = Field(ge=-1000, le=1000, description="m, map frame")
    yaw: float = Field(0.0, ge=-360, le=360, description="degrees, counter-clockwise from the map's x axis")


class Timeouts(_Strict):
    """Default per-attempt budgets by step kind and for the whole mission, s."""

    mission: float = Field(900.0, ge=MIN_TIMEOUT_S, le=86_400)
    explore: float = Field(240.0, ge=MIN_TIMEOUT_S, le=86_400)
    navigate_to: float = Field(180.0, ge=MIN_TIMEOUT_S, le=86_400)
    search_object: float = Field(60.0, ge=MIN_TIMEOUT_S, le=86_400)
    wrist_multiview: float = Field(90.0, ge=MIN_TIMEOUT_S, le=86_400)
    part_query: float = Field(30.0, ge=MIN_TIMEOUT_S, le=86_400)
    grasp: float = Field(90.0, ge=MIN_TIMEOUT_S, le=86_400)


class Mission(_Strict):
    """A mission: where, with which perception, and the steps (or the task text they come from)."""

    name: Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\- ]*$")]
    description: str | None = Field(None, max_length=2000)
    world: Text = Field("kitchen", description="a built-in world name or a world file path")
    perception: PerceptionConfig = Field(default_factory=PerceptionConfig)
    task: Annotated[str, Field(min_length=1, max_length=500)] | None = None
    steps: list[Step] = Field(default_factory=list, max_length=32)
    retries: int = Field(1, ge=0, le=20, description="default extra attempts per step")
    timeouts: Timeouts = Field(default_factory=Timeouts)
    rate_hz: float = Field(10.0, ge=0.1, le=1000, description="tree tick rate on the run's clock, Hz")
    seed: int | None = Field(None, ge=0, le=2**32 - 1)
    start: StartPose | None = None
    battery_min: float = Field(0.15, ge=0, le=1, description="the guard stops the mission when the "
                               "battery's state of charge is below this fraction")

    @field_validator("perception", mode="before")
    @classmethod
    def _perception_shorthand(cls, value: Any) -> Any:
        return {"backend": value} if isinstance(value, str) else value

    @field_validator("steps", mode="before")
    @classmethod
    def _empty_step_params(cls, value: Any) -> Any:
        # "- grasp:" (no parameters) reads as {"grasp": None}: use the defaults.
        if isinstance(value, list):
            return [{next(iter(s)): {}} if isinstance(s, dict) and len(s) == 1 and next(iter(s.values())) is None
                    else s for s in value]
        return value

    @model_validator(mode="after")
    def _task_or_steps(self) -> "Mission":
        if self.task is not None and self.steps:
            raise ValueError("give either 'task' (text) or 'steps', not both")
        if self.task is None and not self.steps:
            raise ValueError("a mission needs 'task' (text) or 'steps' (a list)")
        return self

    def retries_for(self, step: BaseModel) -> int:
        own = step_params(step).retries
        return self.retries if own is None else own

    def timeout_for(self, step: BaseModel) -> float:
        own = step_params(step).timeout
        return float(getattr(self.timeouts, step_name(step))) if own is None else own

    def step_names(self) -> list[str]:
        return [step_name(s) for s in self.steps]


def mission_json_schema() -> dict[str, Any]:
    """JSON Schema of mission files (for editors), with the loader's shorthands
    (`executive.mission_schema`)."""
    from executive.mission_schema import build_schema

    return build_schema(Mission.model_json_schema())
