"""2D teachers (`f_teacher` in the paper): a frame in, a coarse patch feature map out.

A teacher's map is (H', W', D) float32 over a regular patch grid: patch (i, j) covers image rows
[i*H/H', (i+1)*H/H') and columns [j*W/W', (j+1)*W/W'). `TeacherFeatures.patch_index` gives the
patch of each pixel, which is how the projection backend assigns features to depth points.

`SimulatedTeacher` stands in for MaskCLIP in the MuJoCo worlds (see its docstring for exactly
what it computes); `perception.clip.MaskClipTeacher` is the real one for users with CLIP weights.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter

from drivers.camera import RGBDFrame
from perception.text import TextEncoder
from perception.types import PerceptionError


@dataclass(frozen=True)
class TeacherFeatures:
    """A patch feature map for one image of `image_shape` (H, W).

    features: (H', W', D) float32, rows roughly unit length (zero where the teacher saw nothing).
    """

    features: NDArray[np.float32]
    image_shape: tuple[int, int]

    @property
    def grid_shape(self) -> tuple[int, int]:
        return int(self.features.shape[0]), int(self.features.shape[1])

    @property
    def dim(self) -> int:
        return int(self.features.shape[2])

    def flat(self) -> NDArray[np.float32]:
        """(H'*W', D) view, row index = i * W' + j."""
        return self.features.reshape(-1, self.dim)

    def patch_index(self, rows: NDArray[np.integer], cols: NDArray[np.integer]) -> NDArray[np.int64]:
        """Flat patch index (i * W' + j) of the patch holding each pixel (row, col)."""
        H, W = self.image_shape
        hp, wp = self.grid_shape
        i = (np.asarray(rows, dtype=np.int64) * hp) // H
        j = (np.asarray(cols, dtype=np.int64) * wp) // W
        return i * wp + j

    def at_pixels(self, rows: NDArray[np.integer], cols: NDArray[np.integer]) -> NDArray[np.float32]:
        """(N, D) features of the patches holding pixels (rows, cols)."""
        return self.flat()[self.patch_index(rows, cols)]


class Teacher(Protocol):
    """Anything that turns a frame into a `TeacherFeatures` in a text encoder's space."""

    name: str
    dim: int

    def features(self, frame: RGBDFrame) -> TeacherFeatures: ...


def _frame_seed(seed: int, frame_id: str) -> int:
    return (int(seed) * 1_000_003 + zlib.crc32(frame_id.encode("utf-8"))) & 0xFFFFFFFF


class SimulatedTeacher:
    """MaskCLIP-like patch features made from the simulator's object/part segmentation.

    What it does, exactly, for a frame of H x W pixels:

    1. Every segment id with labels (object, part) gets the unit vector
       `normalise(w_obj * E(object) + w_part * E(part))`, E being the text encoder (so the map's
       features live in the text encoder's space and "cup" meets "mug" only through the language
       model). Where part == object the vector is E(object). Pixels that hit nothing (id -1) get 0.
    2. The grid has H' = `patch_rows` (default 30) x W' = round(W H'/H) patches, whatever the
       resolution (MaskCLIP sees a fixed-size input), or ceil(H/p) x ceil(W/p) for a fixed
       `patch_px` = p. Pixel (r, c) belongs to patch (r H' // H, c W' // W). A patch's feature
       is the area-weighted mean of its pixels' vectors: mixed patches at object boundaries mix
       labels, as a ViT patch does.
    3. A Gaussian blur of `blur` patches (sigma) over the grid spreads features across
       boundaries, like MaskCLIP's coarse, bleeding maps.
    4. Seeded Gaussian noise is added per patch and channel, std `noise / sqrt(D)` so the noise
       vector's norm is about `noise` against a unit feature; the seed is derived from the
       teacher's seed and the frame id, so the same frame always gets the same features.
    5. Rows are L2-normalised (rows with nothing stay near zero before noise).

    It needs `frame.segmentation`; real cameras need a real teacher (`MaskClipTeacher`).
    """

    name = "simulated"

    def __init__(
        self,
        text: TextEncoder,
        patch_px: int | None = None,
        patch_rows: int = 30,
        object_weight: float = 0.65,
        part_weight: float = 0.35,
        noise: float = 0.25,
        blur: float = 0.6,
        seed: int = 0,
    ) -> None:
        if (patch_px is not None and patch_px < 1) or patch_rows < 1:
            raise PerceptionError(
                f"simulated teacher: patch_px / patch_rows must be >= 1, got {patch_px} / {patch_rows}"
            )
        if object_weight < 0 or part_weight < 0 or object_weight + part_weight <= 0:
            raise PerceptionError("simulated teacher: object_weight and part_weight must be >= 0, not both 0")
        self.text = text
        self.dim = text.dim
        self.patch_px = None if patch_px is None else int(patch_px)
        self.patch_rows = int(patch_rows)
        self.object_weight = float(object_weight)
        self.part_weight = float(part_weight)
        self.noise = float(noise)
        self.blur = float(blur)
        self.seed = int(seed)
        self._label_vectors: dict[tuple[str, str], NDArray[np.float32]] = {}

    def label_vector(self, object_label: str, part_label: str) -> NDArray[np.float32]:
        """Step 1's unit vector for one (object, part) label pair (cached)."""
        key = (object_label, part_label)
        vec = self._label_vectors.get(key)
        if vec is None:
            if part_label == object_label or self.part_weight == 0:
                vec = self.text.encode([object_label])[0]
            else:
                e = self.text.encode([object_label, part_label])
                vec = self.object_weight * e[0] + self.part_weight * e[1]
                vec = (vec / max(float(np.linalg.norm(vec)), 1e-12)).astype(np.float32)
            self._label_vectors[key] = vec
        return vec

    def features(self, frame: RGBDFrame) -> TeacherFeatures:
        seg = frame.segmentation
        if seg is None:
            raise PerceptionError(
                f"frame {frame.frame_id}: the simulated teacher needs a segmentation "
                "(real cameras need teacher.kind: maskclip)"
            )
        ids = np.asarray(seg.ids)
        H, W = ids.shape
        if self.patch_px is not None:
            hp, wp = -(-H // self.patch_px), -(-W // self.patch_px)
        else:
            hp = min(self.patch_rows, H)
            wp = max(1, min(W, int(round(W * hp / H))))

        uniq, inverse = np.unique(ids.ravel(), return_inverse=True)
        vectors = np.zeros((len(uniq), self.dim), dtype=np.float32)
        for k, sid in enumerate(uniq.tolist()):
            if sid < 0:
                continue
            labels = seg.labels.get(int(sid))
            if labels is None:
                raise PerceptionError(f"frame {frame.frame_id}: segment id {sid} has no entry in the label table")
            vectors[k] = self.label_vector(str(labels[0]), str(labels[1]))

        # The same pixel -> patch rule as TeacherFeatures.patch_index.
        rows = np.repeat((np.arange(H) * hp) // H, W)
        cols = np.tile((np.arange(W) * wp) // W, H)
        patch = rows * wp + cols
        counts = np.bincount(patch * len(uniq) + inverse, minlength=hp * wp * len(uniq))
        counts = counts.reshape(hp * wp, len(uniq)).astype(np.float32)
        area = np.bincount(patch, minlength=hp * wp).astype(np.float32)[:, None]
        feats = (counts / area) @ vectors
        feats = feats.reshape(hp, wp, self.dim)

        if self.blur > 0:
            feats = gaussian_filter(feats, sigma=(self.blur, self.blur, 0), mode="nearest")
        if self.noise > 0:
            rng = np.random.default_rng(_frame_seed(self.seed, frame.frame_id))
            feats = feats + rng.normal(0.0, self.noise / np.sqrt(self.dim), feats.shape).astype(np.float32)
        norms = np.linalg.norm(feats, axis=-1, keepdims=True)
        feats = (feats / np.maximum(norms, 1e-6)).astype(np.float32)
        return TeacherFeatures(feats, (H, W))
