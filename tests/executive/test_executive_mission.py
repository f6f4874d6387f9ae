"""Mission files: the model, the safe YAML loader and `file:line: field: message` errors."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from executive.missions.loader import MissionError, load_mission, mission_to_yaml, parse_mission
from executive.missions.model import Mission, mission_json_schema, step_name

# The built-in steps, in the order of the paper's pipeline (the stable mission contract).
STEP_NAMES = ("explore", "navigate_to", "search_object", "wrist_multiview", "part_query", "grasp")

GOOD = """\
name: mug-by-handle
world: kitchen
perception: geff
steps:
  - explore: {until: [kitchen counter], timeout: 200}
  - navigate_to: {target: kitchen counter, avoid: lawn}
  - search_object: {object: mug, within: kitchen counter}
  - wrist_multiview: {views: 4}
  - part_query: {part: handle}
  - grasp:
retries: 2
"""


def issues_of(text: str | bytes) -> list[str]:
    with pytest.raises(MissionError) as info:
        parse_mission(text, "m.yaml")
    return [str(i) for i in info.value.issues]


def test_a_good_mission_validates_with_its_stable_keys() -> None:
    mission = parse_mission(GOOD, "m.yaml")
    assert mission.name == "mug-by-handle"
    assert mission.world == "kitchen"
    assert mission.perception.backend == "geff"
    assert mission.step_names() == list(STEP_NAMES)
    nav = mission.steps[1].navigate_to
    assert nav.target == "kitchen counter" and nav.avoid == ["lawn"]
    assert mission.steps[3].wrist_multiview.views == 4
    assert mission.steps[5].grasp.method == "open_push_close"


def test_retries_and_timeouts_come_from_the_step_or_the_mission() -> None:
    mission = parse_mission(GOOD, "m.yaml")
    explore, navigate = mission.steps[0], mission.steps[1]
    assert mission.timeout_for(explore) == 200
    assert mission.timeout_for(navigate) == mission.timeouts.navigate_to
    assert mission.retries_for(navigate) == 2
    with_own = parse_mission(GOOD.replace("avoid: lawn}", "avoid: lawn, retries: 0, timeout: 5}"), "m.yaml")
    assert with_own.retries_for(with_own.steps[1]) == 0
    assert with_own.timeout_for(with_own.steps[1]) == 5


def test_every_error_is_reported_with_its_line_and_field() -> None:
    text = """\
name: broken
steps:
  - explore: {until: mug, timeot: 3}
  - navigate_to: {avoid: lawn}
  - serch_object: {object: mug}
  - grasp: {method: yank}
  - {a: 1, b: 2}
retries: -1
"""
    issues = issues_of(text)
    assert issues[0].startswith("m.yaml:3: steps[0].explore.timeot: unknown key")
    assert "did you mean 'timeout'" in issues[0]
    assert issues[1] == "m.yaml:4: steps[1].navigate_to.target: required key is missing"
    assert issues[2].startswith("m.yaml:5: steps[2]: unknown step 'serch_object'")
    assert "did you mean 'search_object'" in issues[2]
    assert issues[3].startswith("m.yaml:6: steps[3].grasp.method:")
    assert issues[4].startswith("m.yaml:7: steps[4]: a step must have exactly one key")
    assert issues[5].startswith("m.yaml:8: retries:")
    assert len(issues) == 6


def test_task_or_steps_but_not_both_nor_neither() -> None:
    assert "either 'task'" in issues_of("name: x\ntask: grasp the mug\nsteps:\n  - grasp:\n")[0]
    assert "needs 'task'" in issues_of("name: x\nworld: lab\n")[0]


@pytest.mark.parametrize(
    ("steps", "field", "words"),
    [
        (["navigate_to: {target: table}", "part_query: {part: handle}"], "steps[1].part_query", "object located"),
        (["navigate_to: {target: table}", "grasp:"], "steps[1].grasp", "nothing located"),
        (
            ["search_object: {object: mug}", "navigate_to: {target: sink}", "grasp:"],
            "steps[2].grasp",
            "nothing located",
        ),
        (["wrist_multiview: {views: 2}"], "steps[0].wrist_multiview", "object located"),
    ],
)
def test_impossible_step_orders_are_errors(steps: list[str], field: str, words: str) -> None:
    text = "name: order\nsteps:\n" + "".join(f"  - {s}\n" for s in steps)
    issues = issues_of(text)
    line = 3 + int(field.split("[")[1].split("]")[0])
    assert issues[0].startswith(f"m.yaml:{line}: {field}: ")
    assert words in issues[0]


def test_a_task_text_is_parsed_into_steps_at_load_time() -> None:
    mission = parse_mission("name: t\ntask: grasp the mug by its handle on the kitchen counter\n", "m.yaml")
    assert mission.step_names() == list(STEP_NAMES)
    assert mission.steps[2].search_object.within == "kitchen counter"
    issue = issues_of("name: t\nworld: lab\ntask: dance a jig\n")[0]
    assert issue.startswith("m.yaml:3: task: cannot understand the task")


@pytest.mark.parametrize(
    ("raw", "words"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00IHDR", "binary"),
        (b"name: \xff\xfe\n", "UTF-8"),
        ("[" * 50_000, "nesting deeper"),
        ("a:\n" + "".join("  " * i + f"k{i}:\n" for i in range(1, 60)), "nesting deeper"),
        (
            "a: &a [x,x,x,x,x,x,x,x,x,x]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b]\n"
            "d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c]\ne: [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d]\n",
            "alias bomb",
        ),
        ("name: a\nname: b\n", "duplicate key"),
        ("x: !!python/object/apply:os.system [ls]\n", "unsupported YAML value"),
        ("name: [unclosed\n", "syntax error"),
        ("", "empty"),
        ("- just\n- a list\n", "must be a mapping"),
        ("a: 1\n---\nb: 2\n", "one YAML document"),
    ],
)
def test_hostile_or_malformed_yaml_is_refused_with_a_clear_message(raw: str | bytes, words: str) -> None:
    issues = issues_of(raw)
    assert len(issues) == 1 and words in issues[0]
    assert issues[0].startswith("m.yaml:")


def test_a_huge_file_is_refused_before_it_is_read(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "huge.yaml"
    path.write_bytes(b"name: x\n" + b"#" * 2_000_000 + b"\n")
    with pytest.raises(MissionError) as info:
        load_mission(path)
    assert "limited to" in str(info.value) and str(path) in str(info.value)


def test_a_missing_file_is_an_error_not_a_traceback(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(MissionError) as info:
        load_mission(tmp_path / "nope.yaml")
    assert "cannot read" in str(info.value)


def test_the_json_schema_describes_every_step() -> None:
    schema = mission_json_schema()
    assert schema["properties"]["name"]["type"] == "string"
    text = str(schema)
    for name in STEP_NAMES:
        assert f"'{name}'" in text


def test_yaml_written_from_a_mission_reads_back_to_the_same_mission() -> None:
    mission = parse_mission(GOOD, "m.yaml")
    again = parse_mission(mission_to_yaml(mission), "again.yaml")
    assert again.steps == mission.steps
    assert (again.name, again.world, again.retries) == (mission.name, mission.world, mission.retries)


# -- properties ---------------------------------------------------------------------------------

texts = st.text(alphabet=st.characters(min_codepoint=97, max_codepoint=122), min_size=1, max_size=12)
step_strategy = st.one_of(
    st.builds(lambda u: {"explore": {"until": u}}, st.lists(texts, max_size=3)),
    st.builds(lambda t, a: {"navigate_to": {"target": t, "avoid": a}}, texts, st.lists(texts, max_size=2)),
    st.builds(lambda o: {"search_object": {"object": o}}, texts),
    st.builds(lambda v: {"wrist_multiview": {"views": v}}, st.integers(1, 12)),
    st.builds(lambda p: {"part_query": {"part": p}}, texts),
    st.just({"grasp": {"method": "open_push_close"}}),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(step_strategy, min_size=1, max_size=8))
def test_any_sequence_of_well_formed_steps_either_validates_or_names_the_step_that_cannot_work(steps) -> None:  # type: ignore[no-untyped-def]
    import yaml

    text = yaml.safe_dump({"name": "gen", "steps": steps}, sort_keys=False)
    try:
        mission = parse_mission(text, "gen.yaml")
    except MissionError as exc:
        for issue in exc.issues:
            assert issue.field.startswith("steps[")
            index = int(issue.field.split("[")[1].split("]")[0])
            step = steps[index]
            if step_name_of(step) == "navigate_to":  # a target that is also avoided makes no sense
                assert step["navigate_to"]["target"] in step["navigate_to"]["avoid"]
            elif step_name_of(step) == "search_object":  # nor an object that says nothing
                assert step["search_object"]["object"] in VAGUE_WORDS
            else:
                assert step_name_of(step) in ("part_query", "wrist_multiview", "grasp")
    else:
        assert [step_name(s) for s in mission.steps] == [step_name_of(s) for s in steps]


from executive.missions.meaning import VAGUE_WORDS  # noqa: E402


def step_name_of(step: dict) -> str:  # type: ignore[type-arg]
    return next(iter(step))


@settings(max_examples=150, deadline=None)
@given(st.one_of(st.binary(max_size=400), st.text(max_size=400)))
def test_arbitrary_input_only_ever_raises_mission_error(raw) -> None:  # type: ignore[no-untyped-def]
    try:
        result = parse_mission(raw, "fuzz.yaml")
    except MissionError as exc:
        assert exc.issues and all(str(i).startswith("fuzz.yaml:") for i in exc.issues)
    else:
        assert isinstance(result, Mission)


yaml_scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), texts, st.floats(allow_nan=False, width=32))
yaml_values = st.recursive(
    yaml_scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(texts, inner, max_size=3)),
    max_leaves=12,
)


@settings(max_examples=100, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(
            ["name", "world", "perception", "task", "steps", "retries", "timeouts", "seed", "start", "bogus"]
        ),
        yaml_values,
        max_size=6,
    )
)
def test_structurally_random_missions_get_located_errors(data) -> None:  # type: ignore[no-untyped-def]
    import yaml

    text = yaml.safe_dump(data)
    try:
        parse_mission(text, "r.yaml")
    except MissionError as exc:
        n_lines = text.count("\n") + 1
        for issue in exc.issues:
            assert 1 <= issue.line <= n_lines
            assert issue.message
