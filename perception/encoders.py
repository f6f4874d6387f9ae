"""The encoders a perception config names: the text encoder and the teacher, built here.

The factories live apart from `text.py`, `teachers.py` and `clip.py` because they choose between
them (a CLIP text encoder, a MaskCLIP teacher): the three modules then import only downwards.
"""

from __future__ import annotations

import threading

from perception.teachers import SimulatedTeacher, Teacher
from perception.text import TextEncoder, sentence_transformer_encoder
from perception.types import PerceptionError

_shared: dict[tuple[str, str], TextEncoder] = {}
_shared_lock = threading.Lock()


def make_text_encoder(config: dict | None = None) -> TextEncoder:
    """Build (or reuse, per process) a text encoder from config.

    config keys: `kind` ("minilm" default, "sentence-transformers", "clip"), `model_path`
    (sentence-transformers directory), and for "clip" the keys of `perception.clip.clip_text_encoder`.
    Encoders are shared per (kind, path) so a process loads the weights once.
    """
    config = dict(config or {})
    kind = str(config.pop("kind", "minilm"))
    key = (kind, repr(sorted(config.items())))
    with _shared_lock:
        if key in _shared:
            return _shared[key]
        if kind == "minilm":
            enc: TextEncoder = sentence_transformer_encoder(None, device=config.get("device", "cpu"))
        elif kind == "sentence-transformers":
            if "model_path" not in config:
                raise PerceptionError("perception.text: kind 'sentence-transformers' needs 'model_path'")
            enc = sentence_transformer_encoder(config["model_path"], device=config.get("device", "cpu"))
        elif kind == "clip":
            from perception.clip import clip_text_encoder  # optional extra: imported only when asked for

            enc = clip_text_encoder(**config)
        else:
            raise PerceptionError(
                f"perception.text.kind: unknown text encoder {kind!r} (minilm, sentence-transformers, clip)"
            )
        _shared[key] = enc
        return enc


def make_teacher(config, text: TextEncoder) -> Teacher:  # type: ignore[no-untyped-def]
    """Build the configured teacher (`perception.config.TeacherConfig`) for `text`'s space."""
    if config.kind == "simulated":
        return SimulatedTeacher(
            text,
            patch_px=config.patch_px,
            patch_rows=config.patch_rows,
            object_weight=config.object_weight,
            part_weight=config.part_weight,
            noise=config.noise,
            blur=config.blur,
            seed=config.seed,
        )
    if config.kind == "maskclip":
        from perception.clip import MaskClipTeacher

        return MaskClipTeacher.from_open_clip(
            config.model, config.weights, input_size=config.input_size, device=config.device
        )
    raise PerceptionError(f"perception.teacher.kind: unknown teacher {config.kind!r}")
