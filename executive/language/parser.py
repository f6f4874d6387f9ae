"""Natural-language tasks -> missions, with a small deterministic parser.

Why hand-written and not a language model: the executive must turn the same words into the same
motion every time, explain exactly what it understood when it does not, and run offline in
microseconds. The commands robots are given are a narrow grammar:

    task      := [polite] clause [("and" | "then" | ",") clause]
    clause    := grasp-verb object-phrase modifier*       "pick up the screwdriver by its grip"
               | nav-verb target-phrase modifier*         "go to the printer"
               | find-verb object-phrase modifier*        "find the red mug on the desk"
               | avoid-clause                             "stay off the lawn"
    modifier  := "by" ["its"|"the"] part                  part phrase
               | ("from"|"on"|"in"|"at"|"near"|...) np    receptacle phrase
               | avoid-clause | "up" | "to me" | "please"
    avoid     := ("stay off"|"keep off"|"avoid"|"without going on"|...) np ("and" np)*
    np        := [det] word{1,6}                          attributes then the head noun
               | np "'s" part  |  part "of" np            possessive and part-of forms

Word lists are data (`GRASP_VERBS`, `NAV_VERBS`, ...) so users' phrasings can be added in one
place. Output is a `Mission` with explicit steps, the same model a YAML file validates into.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass, field

from executive.missions.model import Mission, validate_mission
from skills.registry import specs

MAX_TASK_CHARS = 500
MAX_PHRASE_WORDS = 6

# Longest phrases first when matching (see `_match_phrase`).
GRASP_VERBS = (
    "pick up",
    "pick",
    "grab me",
    "grab",
    "grasp",
    "take",
    "get me",
    "get",
    "fetch me",
    "fetch",
    "bring me",
    "hand me",
    "give me",
    "pass me",
    "bring",
    "hold",
    "lift up",
    "lift",
    "collect",
    "retrieve",
    "seize",
    "pull",
)
NAV_VERBS = (
    "go over to",
    "go to",
    "go towards",
    "navigate to",
    "move to",
    "move over to",
    "walk to",
    "walk over to",
    "head over to",
    "head to",
    "head towards",
    "drive to",
    "get to",
    "come to",
    "approach",
    "visit",
    "return to",
    "go back to",
    "go near",
    "drive over to",
    "move towards",
)
FIND_VERBS = ("look for", "search for", "find", "locate")
AVOID_PHRASES = (
    "stay off of",
    "stay off",
    "staying off",
    "keep off of",
    "keep off",
    "keeping off",
    "stay away from",
    "staying away from",
    "keep away from",
    "keeping away from",
    "stay out of",
    "staying out of",
    "keep out of",
    "keep clear of",
    "stay clear of",
    "avoid",
    "avoiding",
    "not going on",
    "without going on",
    "without going over",
    "without going through",
    "without crossing",
    "without walking on",
    "without driving on",
    "without stepping on",
    "do not go on",
    "do not walk on",
    "do not cross",
    "don't go on",
    "don't walk on",
    "don't cross",
    "never go on",
    "not on",
)
RECEPTACLE_PREPOSITIONS = (
    "on top of",
    "from on top of",
    "off of",
    "out of",
    "from inside",
    "from",
    "on",
    "onto",
    "in",
    "inside",
    "at",
    "near",
    "next to",
    "beside",
    "off",
    "under",
)
PART_PREPOSITIONS = ("by its", "by the", "by their", "by", "using its", "using the", "at its")
DETERMINERS = ("the", "a", "an", "my", "your", "our", "that", "this", "some", "its", "their")
POLITE = (
    "please",
    "could you",
    "can you",
    "would you",
    "will you",
    "robot",
    "hey robot",
    "kindly",
    "now",
    "i want you to",
    "i need you to",
    "go and",
    "go ahead and",
)
IGNORED_TAILS = ("to me", "for me", "over here", "here", "please", "now", "thanks", "thank you")
CONJUNCTIONS = ("and then", "then", "and", "after that", "afterwards")

_STOP_WORDS = set()
for _phrases in (RECEPTACLE_PREPOSITIONS, PART_PREPOSITIONS, CONJUNCTIONS, IGNORED_TAILS):
    for _p in _phrases:
        _STOP_WORDS.add(_p.split()[0])
_STOP_WORDS |= {"up", "of", "while", "but", "without", "avoiding", ",", "'s", "and", "to"}
_STOP_WORDS.discard("by")  # handled explicitly, but "by" also stops a phrase:
_STOP_WORDS.add("by")


class TaskParseError(ValueError):
    """The text is not a task we understand. The message says what was understood and how to
    phrase it; `understood` holds the fields parsed so far."""

    def __init__(self, message: str, understood: dict[str, object] | None = None) -> None:
        super().__init__(message)
        self.understood = dict(understood or {})


@dataclass(frozen=True)
class ObjectPhrase:
    """'the red apple' -> words ('red', 'apple'): attributes then the head noun."""

    words: tuple[str, ...]

    @property
    def text(self) -> str:
        return " ".join(self.words)

    @property
    def head(self) -> str:
        return self.words[-1]

    @property
    def attributes(self) -> tuple[str, ...]:
        return self.words[:-1]


@dataclass
class ParsedTask:
    """What a task says, field by field, and the mission it becomes."""

    text: str
    intent: str  # "grasp" | "navigate" | "find"
    verb: str
    object: ObjectPhrase | None = None
    part: str | None = None
    receptacle: str | None = None
    target: str | None = None  # navigation target (receptacle or place)
    avoid: list[str] = field(default_factory=list)
    mission: Mission | None = None

    @property
    def steps(self) -> list:  # list[Step]
        return list(self.mission.steps) if self.mission is not None else []

    def understood(self) -> dict[str, object]:
        out: dict[str, object] = {"intent": self.intent, "verb": self.verb}
        if self.object is not None:
            out["object"] = self.object.text
        for key in ("part", "receptacle", "target"):
            if getattr(self, key):
                out[key] = getattr(self, key)
        if self.avoid:
            out["avoid"] = list(self.avoid)
        return out


EXAMPLES = (
    '"grasp the mug by its handle on the kitchen counter"',
    '"pick up the screwdriver by its grip from the workbench"',
    '"fetch the red apple from the table"',
    '"go to the printer and stay off the lawn"',
)


def _tokenise(text: str) -> list[str]:
    text = unicodedata.normalize("NFKC", text).lower()
    text = text.replace("\u2019", "'")
    text = re.sub(r"'s\b", " 's", text)
    text = re.sub(r"[,;:]", " , ", text)
    text = re.sub(r"[.!?]+\s*$", "", text.strip())
    tokens = []
    for raw in text.split():
        word = raw.strip('"()[]{}.!?')
        if word:
            tokens.append(word)
    return tokens


def _is_word(token: str) -> bool:
    return re.fullmatch(r"[^\W_][\w\-]*", token) is not None


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = _tokenise(text)
        self.pos = 0

    # -- low level ---------------------------------------------------------------------------
    def _match_phrase(self, phrases: tuple[str, ...]) -> str | None:
        best: str | None = None
        for phrase in phrases:
            words = phrase.split()
            if self.tokens[self.pos : self.pos + len(words)] == words and (
                best is None or len(words) > len(best.split())
            ):
                best = phrase
        if best is not None:
            self.pos += len(best.split())
        return best

    def _skip(self, phrases: tuple[str, ...]) -> None:
        while self.pos < len(self.tokens):
            if self.tokens[self.pos] == ",":
                self.pos += 1
            elif self._match_phrase(phrases) is None:
                return

    def _rest(self) -> str:
        return " ".join(self.tokens[self.pos :])

    def _fail(self, why: str, parsed: ParsedTask | None) -> TaskParseError:
        understood = parsed.understood() if parsed is not None else {}
        said = ", ".join(f"{k} '{v}'" if not isinstance(v, list) else f"{k} {v}" for k, v in understood.items())
        msg = f"cannot understand the task: {why}."
        msg += f" Understood so far: {said}." if said else " Understood nothing yet."
        msg += (
            " Phrase it as a verb, an object and optional 'by its PART', 'from/on the PLACE' and "
            "'stay off the AREA', e.g. " + "; ".join(EXAMPLES) + "."
        )
        return TaskParseError(msg, understood)

    def _noun_phrase(self, parsed: ParsedTask | None, what: str) -> ObjectPhrase:
        self._match_phrase(DETERMINERS)
        words: list[str] = []
        while self.pos < len(self.tokens):
            token = self.tokens[self.pos]
            if token in _STOP_WORDS or token in DETERMINERS and words:
                break
            if not _is_word(token):
                raise self._fail(f"'{token}' is not a word I can use in {what}", parsed)
            words.append(token)
            self.pos += 1
            if len(words) > MAX_PHRASE_WORDS:
                raise self._fail(f"{what} is longer than {MAX_PHRASE_WORDS} words", parsed)
        if not words:
            nxt = f" (found '{self.tokens[self.pos]}')" if self.pos < len(self.tokens) else " (the text ended)"
            raise self._fail(f"expected {what}{nxt}", parsed)
        return ObjectPhrase(tuple(words))

    def _phrase_list(self, parsed: ParsedTask, what: str) -> list[str]:
        items = [self._noun_phrase(parsed, what).text]
        while self.pos < len(self.tokens):
            save = self.pos
            if self._match_phrase(("and", "or", ",", ", and", ", or", "nor")) is None:
                break
            # "... and the road" continues the list; "... and pick up ..." starts a clause.
            if self.pos < len(self.tokens) and self._starts_clause():
                self.pos = save
                break
            try:
                items.append(self._noun_phrase(parsed, what).text)
            except TaskParseError:
                self.pos = save
                break
        return items

    def _starts_clause(self) -> bool:
        save = self.pos
        found = self._match_phrase(GRASP_VERBS + NAV_VERBS + FIND_VERBS + AVOID_PHRASES) is not None
        self.pos = save
        return found

    # -- clauses -----------------------------------------------------------------------------
    def parse(self) -> ParsedTask:
        if not self.tokens:
            raise self._fail("the text is empty", None)
        parsed: ParsedTask | None = None
        avoid: list[str] = []
        while True:
            self._skip(POLITE + CONJUNCTIONS)
            if self.pos >= len(self.tokens):
                break
            if self._match_phrase(AVOID_PHRASES) is not None:
                avoid += self._phrase_list(parsed or ParsedTask(self.text, "?", "?"), "an area to avoid")
                continue
            clause = self._clause(parsed)
            parsed = clause if parsed is None else self._combine(parsed, clause)
        if parsed is None:
            raise self._fail(
                "there is no action (a verb such as 'grasp', 'pick up', 'go to')",
                ParsedTask(self.text, "?", "?", avoid=avoid) if avoid else None,
            )
        for area in avoid:
            if area not in parsed.avoid:
                parsed.avoid.append(area)
        return parsed

    def _combine(self, first: ParsedTask, second: ParsedTask) -> ParsedTask:
        # "go to the table and pick up the mug": the place becomes the receptacle.
        if first.intent == "navigate" and second.intent in ("grasp", "find"):
            second.receptacle = second.receptacle or first.target
            second.avoid = first.avoid + [a for a in second.avoid if a not in first.avoid]
            return second
        raise self._fail("only one action, or 'go to PLACE and pick up OBJECT', is supported per task", first)

    def _clause(self, parsed: ParsedTask | None) -> ParsedTask:
        verb = self._match_phrase(GRASP_VERBS + NAV_VERBS + FIND_VERBS)
        if verb is None:
            token = self.tokens[self.pos]
            where = "at the start" if self.pos == 0 else f"after '{' '.join(self.tokens[: self.pos])}'"
            raise self._fail(f"'{token}' {where} is not a verb I know", parsed)
        intent = "grasp" if verb in GRASP_VERBS else "navigate" if verb in NAV_VERBS else "find"
        clause = ParsedTask(self.text, intent, verb)
        if intent == "navigate":
            clause.target = self._noun_phrase(clause, "a place to go to").text
        else:
            self._object_phrase(clause)
        self._modifiers(clause)
        return clause

    def _object_phrase(self, clause: ParsedTask) -> None:
        first = self._noun_phrase(clause, "an object")
        if self.pos < len(self.tokens) and self.tokens[self.pos] == "'s":
            self.pos += 1  # "the mug's handle"
            clause.object = first
            clause.part = self._noun_phrase(clause, "a part").text
        elif self.pos < len(self.tokens) and self.tokens[self.pos] == "of":
            self.pos += 1  # "the handle of the mug"
            clause.part = first.text
            clause.object = self._noun_phrase(clause, "an object")
        else:
            clause.object = first

    def _avoid_list(self, clause: ParsedTask) -> None:
        for area in self._phrase_list(clause, "an area to avoid"):
            if area not in clause.avoid:
                clause.avoid.append(area)

    def _modifiers(self, clause: ParsedTask) -> None:
        while self.pos < len(self.tokens):
            token = self.tokens[self.pos]
            if token == ",":
                self.pos += 1
                continue
            if self._match_phrase(AVOID_PHRASES) is not None:
                self._avoid_list(clause)
                continue
            if self._starts_clause():
                return  # a new action: the caller parses it
            save = self.pos
            if self._match_phrase(CONJUNCTIONS + ("while", "but", "but not")) is not None:
                if self._match_phrase(AVOID_PHRASES) is not None:
                    self._avoid_list(clause)
                    continue
                self._skip(POLITE)
                if self.pos < len(self.tokens) and self._starts_clause():
                    self.pos = save
                    return
                self.pos = save
                raise self._fail(
                    f"'{self._rest()}' after '{' '.join(self.tokens[: self.pos])}' is not "
                    "an action or an area to avoid",
                    clause,
                )
            if self._match_phrase(IGNORED_TAILS) is not None or self._match_phrase(("up",)) is not None:
                continue
            if clause.intent != "navigate" and self._match_phrase(PART_PREPOSITIONS) is not None:
                if clause.part is not None:
                    raise self._fail("the task names two parts", clause)
                clause.part = self._noun_phrase(clause, "a part").text
                continue
            prep = self._match_phrase(RECEPTACLE_PREPOSITIONS)
            if prep is not None:
                if clause.intent == "navigate":
                    raise self._fail(
                        f"'{prep} ...' after the place is not supported; name the place "
                        "itself (e.g. 'go to the kitchen counter')",
                        clause,
                    )
                if clause.receptacle is not None:
                    raise self._fail("the task names two places to take it from", clause)
                clause.receptacle = self._noun_phrase(clause, "a receptacle (where the object is)").text
                continue
            where = " ".join(self.tokens[: self.pos])
            raise self._fail(f"'{token}' after '{where}' does not fit", clause)


def _slug(parsed: ParsedTask) -> str:
    words = [parsed.intent]
    if parsed.object is not None:
        words += list(parsed.object.words)
    if parsed.part:
        words += parsed.part.split()
    if parsed.target:
        words += parsed.target.split()
    name = "-".join(re.sub(r"[^A-Za-z0-9_]", "", w) or "x" for w in words)
    return name[:80]


@dataclass(frozen=True)
class TaskWords:
    """What a skill spec's `from_task` sees of a parsed task: the intent, the place to go
    (navigation target, else the receptacle, else the object), the object, the receptacle it
    is within, the part and what to avoid."""

    intent: str
    place: str | None
    object: str | None
    within: str | None
    part: str | None
    avoid: tuple[str, ...]


def task_words(parsed: ParsedTask) -> TaskWords:
    obj = parsed.object.text if parsed.object is not None else None
    place = parsed.target if parsed.intent == "navigate" else (parsed.receptacle or obj)
    return TaskWords(
        parsed.intent,
        place,
        obj if parsed.intent != "navigate" else None,
        parsed.receptacle,
        parsed.part,
        tuple(parsed.avoid),
    )


def _mission(parsed: ParsedTask, name: str | None, world: str) -> Mission:
    """The steps every registered skill's `from_task` asks for, in registration order (the
    built-ins' is the paper's pipeline: explore, navigate, search, multiview, part, grasp)."""
    words = task_words(parsed)
    steps = []
    for step_name, spec in specs().items():
        params = spec.from_task(words) if spec.from_task is not None else None
        if params is not None:
            steps.append({step_name: dict(params)})
    return validate_mission({"name": name or _slug(parsed), "world": world, "steps": steps, "description": parsed.text})


_FIELD_WORDS = {
    "target": "the place",
    "until": "the place to explore for",
    "avoid": "the areas to avoid",
    "object": "the object",
    "within": "the place it is on",
    "part": "the part",
    "name": "the name",
    "world": "the world",
    "description": "the task text",
}


def _mission_or_task_error(parsed: ParsedTask, name: str | None, world: str) -> Mission:
    """`_mission`, with every size or value error of the mission model as a TaskParseError."""
    from pydantic import ValidationError

    try:
        return _mission(parsed, name, world)
    except ValidationError as error:
        said = []
        for e in error.errors():
            words = [_FIELD_WORDS[p] for p in e["loc"] if isinstance(p, str) and p in _FIELD_WORDS]
            what = words[-1] if words else ".".join(str(p) for p in e["loc"]) or "the task"
            said.append(f"{what}: {str(e['msg']).removeprefix('Value error, ')}")
        raise TaskParseError(
            "the task cannot become a mission: " + "; ".join(dict.fromkeys(said)), parsed.understood()
        ) from None


def _check_sense(parsed: ParsedTask, mission: Mission) -> None:
    """Refuse a task that parses but makes no sense (a target also avoided, a person to grasp)."""
    from executive.missions.meaning import check_meaning

    problems = check_meaning(mission)
    if problems:
        raise TaskParseError(
            "the task makes no sense: " + "; ".join(msg for _, msg in problems) + ".", parsed.understood()
        )


def parse_task(text: str, name: str | None = None, world: str = "kitchen") -> ParsedTask:
    """Parse a task text; returns its fields and mission. TaskParseError when not understood,
    too long for the mission's limits, or meaningless (see `executive.missions.meaning.check_meaning`)."""
    if not isinstance(text, str):
        raise TaskParseError(f"a task must be text, not {type(text).__name__}")
    if len(text) > MAX_TASK_CHARS:
        raise TaskParseError(f"the task is {len(text)} characters; tasks are limited to {MAX_TASK_CHARS}")
    parsed = _Parser(text).parse()
    parsed.mission = _mission_or_task_error(parsed, name, world)
    _check_sense(parsed, parsed.mission)
    return parsed


def mission_from_task(text: str, name: str | None = None, world: str = "kitchen") -> Mission:
    """The mission a task text becomes (with `task` recorded); TaskParseError when not understood."""
    parsed = parse_task(text, name=name, world=world)
    assert parsed.mission is not None
    return parsed.mission.model_copy(update={"task": text})
