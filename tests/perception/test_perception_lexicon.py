"""Synonyms from WordNet (perception.lexicon) and locate's use of them, on a WordNet of our own
written in the database's format (wndb(5)), so the tests need no system package."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import lexicon
from perception.service import make_perception

#: (lemmas of a synset, first one's most frequent sense first); made up, in WordNet's layout.
SYNSETS = (
    ("zorblat", "mug", "drinking_mug"),
    ("sprocket_key", "hex_key"),
    ("mug", "mugful"),  # a later sense of "mug": must not be used
    ("florn-tip_wand", "florn-tipped_wand", "magic_wand"),
    ("florn-tipped_long_wand",),  # more words between: not the one "florn wand" is short for
)


def write_wordnet(root: Path, synsets=SYNSETS) -> Path:
    """index.noun and data.noun for `synsets`: data lines at their byte offsets, the index
    listing each lemma's synsets in the order given (the first is its most frequent sense)."""
    header = "  1 This is a made-up noun database for tests.\n"
    data, offsets = header.encode(), []
    for words in synsets:
        offset = len(data)
        offsets.append(offset)
        body = " ".join(f"{w} 0" for w in words)
        data += f"{offset:08d} 06 n {len(words):02x} {body} 000 | a test synset\n".encode()
    senses: dict[str, list[int]] = {}
    for words, offset in zip(synsets, offsets):
        for w in words:
            senses.setdefault(w, []).append(offset)
    index = header + "".join(
        f"{lemma} n {len(o)} 1 @ {len(o)} 0 {' '.join(f'{x:08d}' for x in o)}\n" for lemma, o in sorted(senses.items())
    )
    (root / "data.noun").write_bytes(data)
    (root / "index.noun").write_text(index)
    return root


@pytest.fixture
def wordnet(tmp_path, monkeypatch):
    monkeypatch.setenv("GEFF_WORDNET", str(write_wordnet(tmp_path)))
    return tmp_path


def test_the_other_lemmas_of_the_first_sense_are_the_synonyms(wordnet):
    assert lexicon.available()
    assert lexicon.synonyms("zorblat") == ("mug", "drinking mug")
    assert lexicon.synonyms("Sprocket  Key") == ("hex key",)  # case and spacing do not matter
    assert lexicon.synonyms("mug") == ("zorblat", "drinking mug")  # its first sense, not "mugful"


def test_a_name_wordnet_lacks_is_read_as_short_for_the_compound_with_its_first_and_last_words(wordnet):
    # like "felt pen" for WordNet's "felt-tip pen", whose synset holds "magic marker"
    assert lexicon.synonyms("florn wand") == ("florn-tip wand", "florn-tipped wand", "magic wand")
    assert lexicon.synonyms("wand florn") == ()  # the head noun is the last word
    assert lexicon.synonyms("long wand") == ()  # it must start with the first word too
    assert lexicon.synonyms("blue mug") == ()  # no lemma ends "..._mug" starting with "blue"


def test_words_it_does_not_know_and_a_missing_database_give_nothing(wordnet, monkeypatch, tmp_path):
    assert lexicon.synonyms("unicorn") == ()
    monkeypatch.setenv("GEFF_WORDNET", str(tmp_path / "nowhere"))
    assert not lexicon.available() and lexicon.synonyms("zorblat") == ()


@settings(deadline=None)  # the first call reads the index (about 0.7 s)
@given(st.text(max_size=80))
def test_any_text_gives_a_tuple_of_lower_case_words_never_the_text_itself(text):
    words = lexicon.synonyms(text)  # the machine's WordNet, or none
    assert isinstance(words, tuple) and len(words) <= lexicon.MAX_SYNONYMS
    assert all(w == w.lower() and w != " ".join(text.lower().split()) for w in words)


def test_locate_finds_a_thing_by_another_name_and_labels_it_with_the_name_that_found_it(
    wordnet, text_encoder, kitchen_frames
):
    svc = make_perception({})
    for f in kitchen_frames[0]:
        svc.integrate(f)
    found = svc.locate("zorblat")
    assert found and found[0].label == "mug"
    assert svc.locate("mug")[0].centroid == pytest.approx(found[0].centroid)


def test_locate_without_synonyms_finds_nothing_by_a_name_the_encoder_does_not_know(
    wordnet, text_encoder, kitchen_frames
):
    svc = make_perception({"query": {"synonyms": False}})
    for f in kitchen_frames[0]:
        svc.integrate(f)
    assert svc.locate("zorblat") == []
