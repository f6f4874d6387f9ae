"""Language relevance of map features (paper: "Handling Language Query").

Cosine similarity of each point's feature with each text embedding, a softmax with temperature
over positives ∪ negatives, and the summed probability of the positives.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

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
