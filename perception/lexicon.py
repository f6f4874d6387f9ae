"""Other words for the thing a query names, from WordNet ("spanner" -> "wrench").

The text encoder places some everyday synonyms far apart: with the shipped MiniLM encoder a
wrench's feature answers "spanner" at 0.08 (the locate threshold is 0.6), so the robot could
not find a thing asked for by a name people use for it. `MapPerceptionService.locate` therefore
tries the lemmas of the text's most frequent noun sense in WordNet (Princeton WordNet 3.0, its
database files as Debian's `wordnet-base` installs them under /usr/share/wordnet) when the text
itself locates nothing. A name of several words that WordNet lacks is read as short for the
lemma that starts and ends with its first and last words ("felt pen" for "felt-tip pen"). Only that first sense: WordNet lists a word's senses by frequency, and
later ones ("mug" as a face, "cup" as a trophy) would send the search elsewhere. Without the
database nothing is added (`available()` says so).

Why a reader of our own: the database is two text files per part of speech (wndb(5)): an index
sorted by lemma (`lemma pos n_synsets n_pointers [pointers] n_senses n_tagged offsets...`) and a
data file whose lines start at those byte offsets (`offset lexfile type n_words(hex) word lexid
...`). NLTK's reader wants NLTK's own copy of the corpus and its downloader; reading the two
files directly is a few lines.
"""

from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path

WORDNET_DIRS = (Path("/usr/share/wordnet"), Path("/usr/local/share/wordnet"))
"""Where WordNet's database files are looked for (`GEFF_WORDNET` overrides)."""
MAX_SYNONYMS = 4
"""Other words per query text at most."""


def wordnet_dir() -> Path | None:
    """The directory holding WordNet's `index.noun` and `data.noun`, or None."""
    override = os.environ.get("GEFF_WORDNET")
    for d in [Path(override)] if override else WORDNET_DIRS:
        if (d / "index.noun").is_file() and (d / "data.noun").is_file():
            return d
    return None


def available() -> bool:
    """True where WordNet's noun database is installed."""
    return wordnet_dir() is not None


def synonyms(text: str) -> tuple[str, ...]:
    """The other lemmas of `text`'s most frequent noun sense, lower case, spaces for
    underscores, without `text` itself; () when WordNet is absent or does not know the text."""
    key = " ".join(text.lower().split())
    if not key or len(key) > 60:
        return ()
    root = wordnet_dir()
    return () if root is None else _synonyms(key, str(root))


@lru_cache(maxsize=4096)
def _synonyms(key: str, root: str) -> tuple[str, ...]:
    index = _index(Path(root))
    offsets = index.get(key.replace(" ", "_")) or index.get(_compound(key, Path(root)) or "")
    if not offsets:
        return ()
    words = _synset_words(Path(root) / "data.noun", offsets[0])
    out = [w for w in dict.fromkeys(words) if w != key]
    return tuple(out[:MAX_SYNONYMS])


@lru_cache(maxsize=2)
def _index(root: Path) -> dict[str, tuple[int, ...]]:
    """lemma -> synset byte offsets in data.noun, most frequent sense first."""
    index: dict[str, tuple[int, ...]] = {}
    with open(root / "index.noun", encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith(" "):
                continue  # the licence header
            fields = line.split()
            if len(fields) < 4 or not fields[2].isdigit() or not fields[3].isdigit():
                continue
            n_synsets, n_pointers = int(fields[2]), int(fields[3])
            offsets = fields[4 + n_pointers + 2 :]
            if len(offsets) == n_synsets and all(o.isdigit() for o in offsets):
                index[fields[0]] = tuple(int(o) for o in offsets)
    return index


def _compound(key: str, root: Path) -> str | None:
    """The WordNet lemma a multi-word name WordNet lacks is short for: the one that starts with
    its first word, ends with its last (the head noun) and holds its words in order, with the
    fewest other words (ties: the first in the index's order). "felt pen" -> "felt-tip_pen", whose
    synset holds "magic marker": the encoder answers a marker's feature at 0.84 for that and at
    0.47 for "felt pen". None for one word or no such lemma."""
    words = key.split()
    if len(words) < 2:
        return None
    best: tuple[int, str] | None = None
    for lemma, parts in _by_head(root).get(words[-1], ()):
        if parts[0] != words[0] or len(parts) <= len(words) or not _in_order(words, parts):
            continue
        if best is None or len(parts) < best[0]:
            best = (len(parts), lemma)
    return None if best is None else best[1]


def _in_order(words: list[str], parts: tuple[str, ...]) -> bool:
    it = iter(parts)
    return all(w in it for w in words)


@lru_cache(maxsize=2)
def _by_head(root: Path) -> dict[str, list[tuple[str, tuple[str, ...]]]]:
    """Multi-word lemmas by their last word: (lemma, its words split at "_" and "-")."""
    heads: dict[str, list[tuple[str, tuple[str, ...]]]] = {}
    for lemma in _index(root):
        parts = tuple(p for p in re.split(r"[_-]", lemma) if p)
        if len(parts) > 1:
            heads.setdefault(parts[-1], []).append((lemma, parts))
    return heads


def _synset_words(data: Path, offset: int) -> list[str]:
    """The words of the synset whose line starts at byte `offset` of a data file."""
    with open(data, "rb") as f:
        f.seek(offset)
        fields = f.readline().decode("utf-8", errors="replace").split()
    if len(fields) < 4 or not fields[0].isdigit() or int(fields[0]) != offset:
        return []
    try:
        n_words = int(fields[3], 16)
    except ValueError:
        return []
    return [_lemma(w) for w in fields[4 : 4 + 2 * n_words : 2]]


def _lemma(word: str) -> str:
    """A data-file word as text: underscores to spaces, an adjective marker "(a)" dropped."""
    return word.split("(")[0].replace("_", " ").lower()
