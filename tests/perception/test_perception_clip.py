"""MaskCLIP dense features on a small random ViT laid out like open_clip's, and the error paths
when open_clip or the weights are missing. (Real CLIP weights are not part of the test suite.)"""

from __future__ import annotations

import builtins
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402

from drivers.camera import CameraIntrinsics, RGBDFrame  # noqa: E402
from perception.clip import (  # noqa: E402
    MaskClipTeacher,
    clip_text_encoder,
    clip_text_encoder_from_model,
    load_open_clip,
    maskclip_dense_features,
)
from perception.types import PerceptionError  # noqa: E402


class Block(nn.Module):
    def __init__(self, width: int, heads: int) -> None:
        super().__init__()
        self.ln_1 = nn.LayerNorm(width)
        self.attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.ln_2 = nn.LayerNorm(width)
        self.mlp = nn.Sequential(nn.Linear(width, 2 * width), nn.GELU(), nn.Linear(2 * width, width))

    def forward(self, x):  # type: ignore[no-untyped-def]
        y = self.ln_1(x)
        x = x + self.attn(y, y, y, need_weights=False)[0]
        return x + self.mlp(self.ln_2(x))


class TinyViT(nn.Module):
    """open_clip's VisionTransformer layout, tiny and random."""

    def __init__(self, patch: int = 4, grid: int = 4, width: int = 16, layers: int = 2, out_dim: int = 8) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, width, kernel_size=patch, stride=patch, bias=False)
        self.class_embedding = nn.Parameter(torch.randn(width) * 0.1)
        self.positional_embedding = nn.Parameter(torch.randn(grid * grid + 1, width) * 0.1)
        self.ln_pre = nn.LayerNorm(width)
        self.transformer = nn.Module()
        self.transformer.resblocks = nn.ModuleList(Block(width, 2) for _ in range(layers))
        self.transformer.batch_first = True
        self.ln_post = nn.LayerNorm(width)
        self.proj = nn.Parameter(torch.randn(width, out_dim) * 0.2)


@pytest.fixture
def vit():
    torch.manual_seed(0)
    return TinyViT().eval()


def test_dense_features_have_one_row_per_patch(vit):
    with torch.no_grad():
        f = maskclip_dense_features(vit, torch.randn(2, 3, 16, 24))  # non-square: positions interpolated
    assert f.shape == (2, 4, 6, 8)


def test_last_block_uses_only_the_value_path(vit):
    x = torch.randn(1, 3, 16, 16)
    with torch.no_grad():
        ref = maskclip_dense_features(vit, x)
        attn = vit.transformer.resblocks[-1].attn
        d = attn.embed_dim
        attn.in_proj_weight[: 2 * d] += torch.randn(2 * d, d)  # queries and keys: no effect
        vit.transformer.resblocks[-1].mlp[0].weight += 1.0  # nor the MLP
        assert torch.allclose(maskclip_dense_features(vit, x), ref, atol=1e-5)
        attn.in_proj_weight[2 * d :] += torch.randn(d, d)  # values: they are the features
        assert not torch.allclose(maskclip_dense_features(vit, x), ref, atol=1e-3)


def test_earlier_blocks_still_mix_patches(vit):
    x = torch.randn(1, 3, 16, 16)
    with torch.no_grad():
        ref = maskclip_dense_features(vit, x)
        y = x.clone()
        y[..., :4, :4] += 1.0  # change patch (0, 0) only
        out = maskclip_dense_features(vit, y)
    assert not torch.allclose(out[0, 3, 3], ref[0, 3, 3], atol=1e-5)


def test_lnd_layout_gives_the_same_features(vit):
    class LND(nn.Module):
        def __init__(self, block: Block) -> None:
            super().__init__()
            self.inner = block
            self.ln_1, self.attn = block.ln_1, block.attn

        def forward(self, x):  # type: ignore[no-untyped-def]
            return self.inner(x.permute(1, 0, 2)).permute(1, 0, 2)

    x = torch.randn(1, 3, 16, 16)
    with torch.no_grad():
        ref = maskclip_dense_features(vit, x)
        vit.transformer.resblocks = nn.ModuleList(LND(b) for b in vit.transformer.resblocks)
        vit.transformer.batch_first = False
        assert torch.allclose(maskclip_dense_features(vit, x), ref, atol=1e-5)


def test_teacher_maps_a_frame_to_unit_patch_features(vit):
    teacher = MaskClipTeacher(vit, input_size=16)
    assert teacher.dim == 8 and teacher.patch == 4
    K = CameraIntrinsics.from_hfov(64, 48, 60)
    rgb = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    frame = RGBDFrame(rgb, np.ones((48, 64), np.float32), K, np.eye(4), 0.0, "f")
    tf = teacher.features(frame)
    assert tf.image_shape == (48, 64) and tf.grid_shape == (4, 5)  # short side 16 px -> 4 patches
    assert np.allclose(np.linalg.norm(tf.flat(), axis=1), 1.0, atol=1e-5)
    assert tf.patch_index(np.array([47]), np.array([63]))[0] == 4 * 5 - 1


def test_clip_text_encoder_from_any_model_with_encode_text():
    class Fake:
        def encode_text(self, tokens):  # type: ignore[no-untyped-def]
            return tokens.float() @ torch.ones(3, 5)

    enc = clip_text_encoder_from_model(Fake(), lambda texts: torch.tensor([[len(t), 1, 0] for t in texts]))
    e = enc.encode(["a", "mug"])
    assert e.shape == (2, 5) and np.allclose(np.linalg.norm(e, axis=1), 1)


def test_missing_weights_file_is_a_clear_error(tmp_path):
    with pytest.raises(PerceptionError, match="no such file"):
        load_open_clip("ViT-B-16", str(tmp_path / "nope.bin"))
    with pytest.raises(PerceptionError, match="weights file is required"):
        MaskClipTeacher.from_open_clip("ViT-B-16", None)
    with pytest.raises(PerceptionError, match="model name is required"):
        clip_text_encoder(None, None)


def test_missing_open_clip_is_a_clear_error(tmp_path, monkeypatch):
    weights = tmp_path / "w.bin"
    weights.write_bytes(b"0")
    real_import = builtins.__import__

    def no_open_clip(name, *args, **kwargs):  # type: ignore[no-untyped-def]
        if name == "open_clip":
            raise ImportError("No module named 'open_clip'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "open_clip", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_open_clip)
    with pytest.raises(PerceptionError, match="open_clip"):
        MaskClipTeacher.from_open_clip("ViT-B-16", str(weights))


def test_config_selects_the_maskclip_teacher_and_reports_missing_weights():
    from perception.service import make_perception

    with pytest.raises(PerceptionError, match="weights"):
        make_perception({"teacher": {"kind": "maskclip"}})
