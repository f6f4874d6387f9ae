"""Natural-language tasks: the parser's fields, the missions they become, and clear refusals."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executive.language.parser import TaskParseError, mission_from_task, parse_task
from executive.missions.loader import mission_to_yaml, parse_mission


@pytest.mark.parametrize(
    ("text", "fields"),
    [
        (
            "pick up the screwdriver by its grip from the workbench",
            {"intent": "grasp", "object": "screwdriver", "part": "grip", "receptacle": "workbench"},
        ),
        ("go to the printer and stay off the lawn", {"intent": "navigate", "target": "printer", "avoid": ["lawn"]}),
        ("grasp the mug by the handle", {"intent": "grasp", "object": "mug", "part": "handle"}),
        (
            "grasp the mug by its handle on the kitchen counter",
            {"intent": "grasp", "object": "mug", "part": "handle", "receptacle": "kitchen counter"},
        ),
        ("fetch the red apple from the table", {"intent": "grasp", "object": "red apple", "receptacle": "table"}),
        (
            "Please pick the mug up from the table, by the handle.",
            {"intent": "grasp", "object": "mug", "part": "handle", "receptacle": "table"},
        ),
        ("grab the cart by its bar", {"intent": "grasp", "object": "cart", "part": "bar"}),
        ("grasp the handle of the mug", {"intent": "grasp", "object": "mug", "part": "handle"}),
        ("grasp the mug's handle", {"intent": "grasp", "object": "mug", "part": "handle"}),
        ("go to the table and pick up the mug", {"intent": "grasp", "object": "mug", "receptacle": "table"}),
        (
            "navigate to the car without crossing the lawn and the road",
            {"intent": "navigate", "target": "car", "avoid": ["lawn", "road"]},
        ),
        ("avoid the lawn and go to the printer", {"intent": "navigate", "target": "printer", "avoid": ["lawn"]}),
        ("find the blue bottle on the desk", {"intent": "find", "object": "blue bottle", "receptacle": "desk"}),
        ("bring me the hand lotion", {"intent": "grasp", "object": "hand lotion"}),
        ("head over to the kitchen counter", {"intent": "navigate", "target": "kitchen counter"}),
        (
            "could you please grab me the cup from the shelf",
            {"intent": "grasp", "object": "cup", "receptacle": "shelf"},
        ),
        ("hand me the wrench by its handle", {"intent": "grasp", "object": "wrench", "part": "handle"}),
        ("go back to the desk, avoiding the carpet", {"intent": "navigate", "target": "desk", "avoid": ["carpet"]}),
    ],
)
def test_commands_users_say_parse_to_their_fields(text: str, fields: dict) -> None:  # type: ignore[type-arg]
    understood = parse_task(text).understood()
    for key, value in fields.items():
        assert understood[key] == value, key
    assert set(understood) - {"verb"} == set(fields)


def test_a_part_task_becomes_the_full_part_level_pipeline() -> None:
    mission = mission_from_task("grasp the mug by its handle on the kitchen counter")
    assert mission.step_names() == ["explore", "navigate_to", "search_object", "wrist_multiview", "part_query", "grasp"]
    assert mission.steps[0].explore.until == ["kitchen counter"]
    assert mission.steps[1].navigate_to.target == "kitchen counter"
    assert mission.steps[2].search_object.object == "mug"
    assert mission.steps[2].search_object.within == "kitchen counter"
    assert mission.steps[4].part_query.part == "handle"
    assert mission.task == "grasp the mug by its handle on the kitchen counter"


def test_object_level_and_navigation_only_tasks_have_no_part_steps() -> None:
    assert mission_from_task("fetch the red apple from the table").step_names() == [
        "explore",
        "navigate_to",
        "search_object",
        "grasp",
    ]
    nav = mission_from_task("go to the printer and stay off the lawn")
    assert nav.step_names() == ["explore", "navigate_to"]
    assert nav.steps[1].navigate_to.avoid == ["lawn"]


def test_the_dry_run_yaml_is_a_valid_mission_file_with_the_same_steps() -> None:
    mission = mission_from_task("pick up the screwdriver by its grip from the workbench", world="lab")
    again = parse_mission(mission_to_yaml(mission), "dry.yaml")
    assert again.steps == mission.steps and again.world == "lab"


@pytest.mark.parametrize(
    ("text", "understood", "why"),
    [
        ("dance wildly", {}, "'dance' at the start is not a verb"),
        ("grasp", {"verb": "grasp"}, "expected an object"),
        ("grasp the mug and sing", {"object": "mug"}, "'and sing'"),
        ("pick up the mug from the table from the shelf", {"receptacle": "table"}, "two places"),
        ("grasp the mug @ the table", {"verb": "grasp"}, "'@'"),
        ("", {}, "empty"),
        ("grasp the " + "very " * 10 + "big mug", {"verb": "grasp"}, "longer than"),
    ],
)
def test_text_it_cannot_understand_says_what_it_understood_and_how_to_phrase_it(
    text: str,
    understood: dict,
    why: str,  # type: ignore[type-arg]
) -> None:
    with pytest.raises(TaskParseError) as info:
        parse_task(text)
    message = str(info.value)
    assert why in message
    assert "e.g." in message and "grasp the mug by its handle" in message
    for key, value in understood.items():
        assert info.value.understood[key] == value


# -- generated sentences from the grammar --------------------------------------------------------

nouns = st.sampled_from(["mug", "screwdriver", "apple", "cart", "bottle", "dog toy", "hand lotion", "hammer"])
adjectives = st.lists(st.sampled_from(["red", "blue", "small", "wooden", "green", "metal"]), max_size=2, unique=True)
parts = st.sampled_from(["handle", "grip", "bar", "lid", "cap"])
places = st.sampled_from(["table", "kitchen counter", "workbench", "shelf", "desk", "car trunk"])
areas = st.lists(st.sampled_from(["lawn", "road", "carpet", "grass"]), min_size=1, max_size=2, unique=True)
grasp_verbs = st.sampled_from(["pick up", "grab", "grasp", "take", "fetch", "get", "bring me", "retrieve"])
nav_verbs = st.sampled_from(["go to", "navigate to", "move to", "head to", "walk to", "approach"])
dets = st.sampled_from(["the", "a", "my", "that"])
part_preps = st.sampled_from(["by its", "by the"])
place_preps = st.sampled_from(["from the", "on the", "at the", "in the", "off the"])
avoid_preps = st.sampled_from(["and stay off the", "while avoiding the", "without crossing the", "and keep off the"])


@st.composite
def grasp_sentences(draw):  # type: ignore[no-untyped-def]
    noun, adjs = draw(nouns), draw(adjectives)
    obj = " ".join([*adjs, noun])
    part = draw(st.none() | parts)
    place = draw(st.none() | places)
    pieces = [draw(grasp_verbs), draw(dets), obj]
    mods = []
    if part:
        mods.append(f"{draw(part_preps)} {part}")
    if place:
        mods.append(f"{draw(place_preps)} {place}")
    pieces += draw(st.permutations(mods)) if mods else []
    avoid = draw(st.none() | areas)
    if avoid:
        pieces.append(draw(avoid_preps) + " " + " and the ".join(avoid))
    polite = draw(st.sampled_from(["", "please ", "could you "]))
    return polite + " ".join(pieces), {"object": obj, "part": part, "receptacle": place, "avoid": avoid or []}


@st.composite
def nav_sentences(draw):  # type: ignore[no-untyped-def]
    place, avoid = draw(places), draw(st.none() | areas)
    text = f"{draw(nav_verbs)} the {place}"
    if avoid:
        text += " " + draw(avoid_preps) + " " + " and the ".join(avoid)
    return text, {"target": place, "avoid": avoid or []}


@settings(max_examples=200, deadline=None)
@given(grasp_sentences())
def test_generated_grasp_sentences_parse_to_the_fields_they_were_built_from(case) -> None:  # type: ignore[no-untyped-def]
    text, expected = case
    parsed = parse_task(text)
    assert parsed.intent == "grasp"
    assert parsed.object is not None and parsed.object.text == expected["object"]
    assert parsed.part == expected["part"]
    assert parsed.receptacle == expected["receptacle"]
    assert parsed.avoid == expected["avoid"]
    names = parsed.mission.step_names()  # type: ignore[union-attr]
    assert ("part_query" in names) == (expected["part"] is not None)
    assert names[-1] == "grasp"


@settings(max_examples=100, deadline=None)
@given(nav_sentences())
def test_generated_navigation_sentences_parse_to_target_and_avoid(case) -> None:  # type: ignore[no-untyped-def]
    text, expected = case
    parsed = parse_task(text)
    assert (parsed.intent, parsed.target, parsed.avoid) == ("navigate", expected["target"], expected["avoid"])
    assert parsed.mission.steps[-1].navigate_to.avoid == expected["avoid"]  # type: ignore[union-attr]


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300))
def test_arbitrary_text_never_crashes_the_parser(text: str) -> None:
    try:
        parsed = parse_task(text)
    except TaskParseError as exc:
        assert str(exc).startswith(("cannot understand the task", "the task is"))
    else:
        assert parsed.mission is not None and parsed.mission.steps


words = st.sampled_from(
    [
        "grasp",
        "the",
        "mug",
        "by",
        "its",
        "handle",
        "on",
        "table",
        "and",
        "stay",
        "off",
        "lawn",
        "go",
        "to",
        "pick",
        "up",
        "from",
        ",",
        "of",
        "'s",
        "please",
        "avoid",
        "then",
    ]
)


@settings(max_examples=300, deadline=None)
@given(st.lists(words, max_size=14))
def test_word_salad_from_the_vocabulary_never_crashes_the_parser(tokens: list[str]) -> None:
    try:
        parse_task(" ".join(tokens))
    except TaskParseError:
        pass


@settings(max_examples=60, deadline=None)
@given(st.one_of(grasp_sentences(), nav_sentences()))
def test_every_parsed_task_prints_as_mission_yaml_that_validates_to_the_same_steps(case) -> None:  # type: ignore[no-untyped-def]
    text, _ = case
    mission = mission_from_task(text)
    again = parse_mission(mission_to_yaml(mission), "dry-run.yaml")
    assert again.steps == mission.steps
