"""CLIP text encoder and MaskCLIP dense teacher, for users with open_clip and weights on disk.

`open_clip_torch` is an optional dependency (`pip install geff-mm[clip]`); nothing here imports
it until a model is loaded, and a missing package or weights file is a `PerceptionError` that
says what to install or which path is wrong.

MaskCLIP (Zhou et al., "Extract Free Dense Labels from CLIP") turns CLIP's image encoder into a
dense teacher: run the ViT up to its last block, then for the last block take only the value
path of the attention, `out_proj(v_proj(ln_1(x)))`, with no query-key mixing, no residual and no
MLP; the patch tokens then go through `ln_post` and `proj` into the joint text-image space.
`maskclip_dense_features` does this for any module laid out like open_clip's
`VisionTransformer` (conv1, class_embedding, positional_embedding, ln_pre,
transformer.resblocks[*].{ln_1, attn: nn.MultiheadAttention}, ln_post, proj), so it is tested
with a small randomly initialised ViT of that layout.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from drivers.camera import RGBDFrame
from perception.teachers import TeacherFeatures
from perception.text import CachedTextEncoder
from perception.types import PerceptionError

# CLIP's image normalisation (the constants the OpenAI models were trained with).
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


def _require_open_clip():  # type: ignore[no-untyped-def]
    try:
        import open_clip
    except ImportError as exc:
        raise PerceptionError(
            "perception: the CLIP/MaskCLIP teacher needs open_clip "
            "(pip install 'geff-mm[clip]', i.e. open_clip_torch, which also needs torchvision); "
            f"import failed: {exc}"
        ) from exc
    return open_clip


def _check_weights(weights: str | None, what: str) -> str:
    if not weights:
        raise PerceptionError(f"perception.{what}.weights: a CLIP weights file is required (path on disk)")
    if not os.path.isfile(weights):
        raise PerceptionError(f"perception.{what}.weights: no such file {weights!r}")
    return weights


def load_open_clip(model: str, weights: str | None, device: str = "cpu", what: str = "teacher"):  # type: ignore[no-untyped-def]
    """(model, tokenizer) from open_clip with local weights; never downloads."""
    path = _check_weights(weights, what)
    open_clip = _require_open_clip()
    try:
        clip_model, _, _ = open_clip.create_model_and_transforms(model, pretrained=path, device=device)
        tokenizer = open_clip.get_tokenizer(model)
    except Exception as exc:
        raise PerceptionError(f"perception.{what}: cannot load open_clip model {model!r} from {path!r}: {exc}") from exc
    clip_model.eval()
    return clip_model, tokenizer


def clip_text_encoder_from_model(
    clip_model: Any, tokenizer: Any, name: str = "clip", device: str = "cpu"
) -> CachedTextEncoder:
    """A cached text encoder around any model with `encode_text(tokens)` and a tokenizer."""
    import torch

    with torch.no_grad():
        dim = int(clip_model.encode_text(tokenizer(["a"]).to(device)).shape[-1])

    def embed(texts: list[str]) -> NDArray[np.floating]:
        with torch.no_grad():
            return clip_model.encode_text(tokenizer(texts).to(device)).float().cpu().numpy()

    return CachedTextEncoder(name, dim, embed)


def clip_text_encoder(
    model: str | None = None, weights: str | None = None, device: str = "cpu", **_: Any
) -> CachedTextEncoder:
    """CLIP's text tower from open_clip (`perception.text.kind: clip`)."""
    if not model:
        raise PerceptionError(
            "perception.text.model: an open_clip model name is required for kind 'clip' (e.g. ViT-B-16)"
        )
    clip_model, tokenizer = load_open_clip(model, weights, device, what="text")
    return clip_text_encoder_from_model(clip_model, tokenizer, name=f"clip:{model}", device=device)


def _interpolate_positions(pos: "torch.Tensor", gh: int, gw: int) -> "torch.Tensor":  # noqa: F821
    """(1 + g*g, C) positional embedding -> (1 + gh*gw, C), bicubic on the patch grid."""
    import torch
    import torch.nn.functional as F

    cls, grid = pos[:1], pos[1:]
    g = int(round(grid.shape[0] ** 0.5))
    if g * g != grid.shape[0]:
        raise PerceptionError(f"maskclip: positional embedding of {grid.shape[0]} patches is not a square grid")
    if (gh, gw) == (g, g):
        return pos
    grid = grid.reshape(1, g, g, -1).permute(0, 3, 1, 2)
    grid = F.interpolate(grid, size=(gh, gw), mode="bicubic", align_corners=False)
    return torch.cat([cls, grid.permute(0, 2, 3, 1).reshape(gh * gw, -1)], dim=0)


def maskclip_dense_features(visual: Any, image: "torch.Tensor") -> "torch.Tensor":  # noqa: F821
    """MaskCLIP patch features (B, gh, gw, D) of a normalised image batch (B, 3, H, W).

    H and W must be multiples of the patch size (`visual.conv1.stride`). The rows are the
    projected value embeddings of the last block (see the module docstring), not normalised.
    """
    import torch
    import torch.nn.functional as F

    x = visual.conv1(image)  # (B, C, gh, gw)
    B, C, gh, gw = x.shape
    x = x.reshape(B, C, gh * gw).permute(0, 2, 1)
    cls = visual.class_embedding.reshape(1, 1, C).expand(B, 1, C).to(x.dtype)
    x = torch.cat([cls, x], dim=1)
    x = x + _interpolate_positions(visual.positional_embedding, gh, gw).to(x.dtype)
    x = visual.ln_pre(x)
    blocks = list(visual.transformer.resblocks)
    batch_first = bool(getattr(visual.transformer, "batch_first", False))
    if not batch_first:
        x = x.permute(1, 0, 2)
    for block in blocks[:-1]:
        x = block(x)
    if not batch_first:
        x = x.permute(1, 0, 2)
    last = blocks[-1]
    attn = last.attn
    d = attn.embed_dim
    v = F.linear(
        last.ln_1(x),
        attn.in_proj_weight[2 * d :],
        attn.in_proj_bias[2 * d :] if attn.in_proj_bias is not None else None,
    )
    v = attn.out_proj(v)
    v = visual.ln_post(v[:, 1:, :])
    if getattr(visual, "proj", None) is not None:
        v = v @ visual.proj
    return v.reshape(B, gh, gw, -1)


class MaskClipTeacher:
    """Dense CLIP features of a frame's RGB image (paper: `f_teacher`, MaskCLIP-style).

    The image is resized (bilinear) so its short side is `input_size` pixels, both sides
    rounded to multiples of the patch size, normalised with CLIP's mean and std; the patch grid
    covers the whole image, so `TeacherFeatures.patch_index` maps pixels to patches.
    """

    name = "maskclip"

    def __init__(self, visual: Any, input_size: int = 448, device: str = "cpu") -> None:
        import torch

        self.visual = visual.eval()
        self.device = torch.device(device)
        self.input_size = int(input_size)
        stride = visual.conv1.stride
        self.patch = int(stride[0] if isinstance(stride, (tuple, list)) else stride)
        with torch.no_grad():
            probe = torch.zeros(1, 3, self.patch * 2, self.patch * 2, device=self.device)
            self.dim = int(maskclip_dense_features(self.visual, probe).shape[-1])

    @classmethod
    def from_open_clip(
        cls, model: str, weights: str | None, input_size: int = 448, device: str = "cpu"
    ) -> "MaskClipTeacher":
        clip_model, _ = load_open_clip(model, weights, device, what="teacher")
        return cls(clip_model.visual, input_size=input_size, device=device)

    def _input_shape(self, H: int, W: int) -> tuple[int, int]:
        scale = self.input_size / min(H, W)
        p = self.patch
        return max(p, int(round(H * scale / p)) * p), max(p, int(round(W * scale / p)) * p)

    def features(self, frame: RGBDFrame) -> TeacherFeatures:
        import torch
        import torch.nn.functional as F

        rgb = np.asarray(frame.rgb)
        H, W = rgb.shape[:2]
        h, w = self._input_shape(H, W)
        with torch.no_grad():
            x = torch.from_numpy(np.ascontiguousarray(rgb)).to(self.device).permute(2, 0, 1)[None].float() / 255.0
            x = F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)
            mean = torch.tensor(CLIP_MEAN, device=self.device).reshape(1, 3, 1, 1)
            std = torch.tensor(CLIP_STD, device=self.device).reshape(1, 3, 1, 1)
            feats = maskclip_dense_features(self.visual, (x - mean) / std)[0]
            feats = F.normalize(feats.float(), dim=-1)
        return TeacherFeatures(feats.cpu().numpy().astype(np.float32), (H, W))
