"""Language relevance of map features (paper: "Handling Language Query").

Cosine similarity of each point's feature with each text embedding, a softmax with temperature
over positives ∪ negatives, and the summed probability of the positives.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Hashable, Sequence

import numpy as np
from numpy.typing import NDArray

from perception.pointmap import PointMap

_CHUNK = 32768  # rows per block: bounds the float32 temporaries when features are float16


def cosine_similarity(
    features: NDArray[np.floating], text: NDArray[np.float32], unit: bool = False
) -> NDArray[np.float32]:
    """(N, D) features (any length, any float dtype) x (K, D) unit text rows -> (N, K) cosines.

    Zero-length features get similarity 0 to everything. `unit=True` promises unit rows (the
    norms are then skipped).
    """
    if unit and features.dtype == np.float32:
        return np.asarray(features @ np.ascontiguousarray(text.T, dtype=np.float32), dtype=np.float32)
    n = features.shape[0]
    out = np.empty((n, text.shape[0]), dtype=np.float32)
    t = np.ascontiguousarray(text.T, dtype=np.float32)
    for start in range(0, n, _CHUNK):
        block = np.asarray(features[start : start + _CHUNK], dtype=np.float32)
        if unit:
            out[start : start + _CHUNK] = block @ t
            continue
        norms = np.sqrt(np.einsum("ij,ij->i", block, block))
        out[start : start + _CHUNK] = (block @ t) / np.maximum(norms, 1e-12)[:, None]
    return out


def softmax_relevance(similarity: NDArray[np.float32], n_positive: int, temperature: float) -> NDArray[np.float64]:
    """Sum over the first `n_positive` columns of softmax(similarity / temperature) per row."""
    if similarity.shape[0] == 0:
        return np.zeros(0)
    logits = similarity / np.float32(temperature)
    logits = logits - logits.max(axis=1, keepdims=True)
    e = np.exp(logits)
    return (e[:, :n_positive].sum(axis=1) / e.sum(axis=1)).astype(np.float64)


def merge_prompts(positives: Sequence[str], negatives: Sequence[str]) -> tuple[list[str], list[str]]:
    """Positives once each; negatives without duplicates or anything that is also a positive
    (a query for "floor" must not compete with the default negative "floor")."""
    pos = list(dict.fromkeys(positives))
    lowered = {p.lower() for p in pos}
    neg = [n for n in dict.fromkeys(negatives) if n.lower() not in lowered]
    return pos, neg


@dataclass
class _Relevance:
    version: int
    similarity: NDArray[np.float32]  # (n, K)
    scores: NDArray[np.float64]  # (n,)


class RelevanceCache:
    """Per-point relevance to a few text sets on a changing `PointMap`, kept between calls.

    A call on the map version it last saw for these texts answers from memory; after the map
    changed, only the rows `PointMap.changed` marks as newer are scored again (a head frame
    touches a tenth of a kitchen's voxels), every other row keeps its similarity and score;
    a map without `changed` is scored whole. The rows are computed as the full product would
    compute them: a row's score depends on that row alone. What may differ is the last float32
    bit of a cosine where BLAS takes another kernel for a block of rows, which the softmax's
    1/temperature magnifies to about 1e-6 in a score (seen: 1.1e-6 on the analytic kitchen);
    a test holds incremental scores within 1e-5 of a fresh computation. Holds up to `size` text sets (least recently used dropped)."""

    def __init__(self, size: int = 8) -> None:
        self.size = int(size)
        self._entries: OrderedDict[Hashable, _Relevance] = OrderedDict()
        self.rows_scored = 0  # rows computed, for tests and the bench

    def clear(self) -> None:
        self._entries.clear()

    def scores(
        self, pm: PointMap, key: Hashable, text: NDArray[np.float32], n_positive: int, temperature: float
    ) -> NDArray[np.float64]:
        """Relevance (N,) of every point of `pm` for the unit text rows `text` (K, D), the first
        `n_positive` positives (softmax with `temperature`); `key` names the text set. A copy:
        the caller may keep or change it."""
        n = len(pm)
        entry = self._entries.get(key)
        if entry is not None and entry.version == pm.version and len(entry.scores) == n:
            self._entries.move_to_end(key)
            return entry.scores.copy()
        if entry is None or pm.changed is None or entry.version > pm.version:
            sims = cosine_similarity(pm.features, text, unit=pm.unit_features)
            entry = _Relevance(pm.version, sims, softmax_relevance(sims, n_positive, temperature))
            self.rows_scored += n
        else:
            old = len(entry.scores)
            stale = np.asarray(pm.changed) > entry.version
            stale[old:] = True  # rows the entry never had
            rows = np.flatnonzero(stale)
            if n != old:
                entry.similarity = _resized(entry.similarity, n)
                entry.scores = _resized(entry.scores, n)
            if len(rows):
                sims = cosine_similarity(pm.features[rows], text, unit=pm.unit_features)
                entry.similarity[rows] = sims
                entry.scores[rows] = softmax_relevance(sims, n_positive, temperature)
            entry.version = pm.version
            self.rows_scored += len(rows)
        self._entries[key] = entry
        self._entries.move_to_end(key)
        while len(self._entries) > self.size:
            self._entries.popitem(last=False)
        return entry.scores.copy()


def _resized(a: NDArray, n: int) -> NDArray:
    """`a` with `n` rows: truncated, or extended with uninitialised rows."""
    if len(a) >= n:
        return a[:n].copy()
    out = np.empty((n, *a.shape[1:]), a.dtype)
    out[: len(a)] = a
    return out
