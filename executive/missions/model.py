"""The mission model: what a mission file (or a parsed natural-language task) says to do.

Stable keys (DESIGN.md, read by code outside the project): `name`, `world`, `perception`, and
either `task` (text) or `steps`, a list of one-key mappings in order. The steps are the skills
registered now (`skills.registry`: the built-in explore, navigate_to, search_object,
wrist_multiview, part_query and grasp, and those of installed `geff.skills` entry points and of
the modules a mission names under `plugins:`); each step's keys are its spec's params model.
The model is built from that registry (`mission_model()`), so nothing here lists the steps.

Every step also takes `retries` and `timeout` (overriding the mission-wide `retries` and
`timeouts`, whose defaults are the specs'). `perception` is the perception service's
configuration (`perception.config.PerceptionConfig`; `perception: geff` is short for
`{backend: geff}`). Times are seconds of the run's clock (simulated time in simulation).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, create_model, field_validator, model_validator

# The mission's `perception:` mapping is the perception service's own configuration.
from perception.config import PerceptionConfig
from skills.registry import load_plugins, registry_version, specs
from skills.spec import MIN_TIMEOUT_S, SkillSpec, StepParams, Text


class _Strict(BaseModel):
    # allow_inf_nan=False: NaN and inf are refused as such ("should be a finite number"), not
    # by a range check that NaN fails with a misleading bound. strict: `retries: true` or
    # `timeout: "10"` is an error, not 1 or 10.0 (and the JSON Schema says the same,
    # executive.missions.schema).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


def _camel(name: str) -> str:
    return "".join(w.title() for w in name.split("_"))


def _step_tag(names: frozenset[str]) -> Any:
    def tag(value: Any) -> str | None:
        if isinstance(value, dict) and len(value) == 1:
            key = next(iter(value))
            return key if key in names else None
        if isinstance(value, BaseModel):
            return next(iter(type(value).model_fields))
        return None

    return tag


@lru_cache(maxsize=256)
def _step_model(spec: SkillSpec) -> type[BaseModel]:
    """`{name: params}`: the one-key mapping a mission file writes for the step."""
    default = Field(default_factory=spec.params) if spec.params_optional else ...
    return create_model(
        f"{_camel(spec.name)}Step",
        __base__=_Strict,
        __doc__=spec.summary or None,
        **{spec.name: (spec.params, default)},
    )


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


class Mission(_Strict):
    """A mission: where, with which perception, and the steps (or the task text they come from)."""

    name: Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\- ]*$")]
    description: str | None = Field(None, max_length=2000)
    world: Text = Field("kitchen", description="a built-in world name or a world file path")
    perception: PerceptionConfig = Field(default_factory=PerceptionConfig)
    task: Annotated[str, Field(min_length=1, max_length=500)] | None = None
    plugins: list[Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")]] = Field(
        default_factory=list,
        max_length=32,
        description="Python modules to import before the steps are read: they register skills",
    )
    steps: list[Any] = Field(default_factory=list, max_length=32)
    retries: int = Field(1, ge=0, le=20, description="default extra attempts per step")
    timeouts: Any = None
    rate_hz: float = Field(10.0, ge=0.1, le=1000, description="tree tick rate on the run's clock, Hz")
    seed: int | None = Field(None, ge=0, le=2**32 - 1)
    start: StartPose | None = None
    battery_min: float = Field(
        0.15,
        ge=0,
        le=1,
        description="the guard stops the mission when the battery's state of charge is below this fraction",
    )

    @field_validator("perception", mode="before")
    @classmethod
    def _perception_shorthand(cls, value: Any) -> Any:
        return {"backend": value} if isinstance(value, str) else value

    @field_validator("steps", mode="before")
    @classmethod
    def _empty_step_params(cls, value: Any) -> Any:
        # "- grasp:" (no parameters) reads as {"grasp": None}: use the defaults.
        if isinstance(value, list):
            return [
                {next(iter(s)): {}} if isinstance(s, dict) and len(s) == 1 and next(iter(s.values())) is None else s
                for s in value
            ]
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


def _timeouts_model(all_specs: dict[str, SkillSpec]) -> type[BaseModel]:
    fields: dict[str, Any] = {
        "mission": (float, Field(900.0, ge=MIN_TIMEOUT_S, le=86_400, description="the whole mission, s"))
    }
    for name, spec in all_specs.items():
        fields[name] = (float, Field(spec.timeout, ge=MIN_TIMEOUT_S, le=86_400, description=f"{name}, per attempt, s"))
    return create_model(
        "Timeouts",
        __base__=_Strict,
        __doc__="Default per-attempt budgets by step kind and for the whole mission, s.",
        **fields,
    )


@lru_cache(maxsize=8)
def _mission_model(version: int) -> type[Mission]:
    all_specs = specs()
    names = frozenset(all_specs)
    step = Annotated[
        Union[tuple(Annotated[_step_model(spec), Tag(name)] for name, spec in all_specs.items())],  # type: ignore[valid-type]
        Discriminator(
            _step_tag(names),
            custom_error_type="unknown_step",
            custom_error_message="a step is a one-key mapping whose key is one of: " + ", ".join(all_specs),
        ),
    ]
    timeouts = _timeouts_model(all_specs)
    return create_model(
        "Mission",
        __base__=Mission,
        __doc__=Mission.__doc__,
        steps=(list[step], Field(default_factory=list, max_length=32)),  # type: ignore[valid-type]
        timeouts=(timeouts, Field(default_factory=timeouts)),
    )


def mission_model() -> type[Mission]:
    """The mission model for the skills registered now (built-ins, entry points, plugins)."""
    return _mission_model(registry_version())


def step_names() -> list[str]:
    """Every step a mission may name, built-ins first in pipeline order."""
    return list(specs())


def validate_mission(data: Any) -> Mission:
    """Validate plain data into a Mission: the `plugins:` it names are imported first, so
    their steps can be read (pydantic's ValidationError on bad data; PluginError on a bad plugin)."""
    if isinstance(data, dict) and isinstance(data.get("plugins"), list):
        load_plugins([p for p in data["plugins"] if isinstance(p, str)])
    return mission_model().model_validate(data)


def mission_json_schema() -> dict[str, Any]:
    """JSON Schema of mission files (for editors), with the loader's shorthands
    (`executive.missions.schema`), for the skills registered now."""
    from executive.missions.schema import build_schema

    return build_schema(mission_model().model_json_schema())
