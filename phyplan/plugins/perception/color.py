"""The built-in detector: segment by the objects' declared colours, back-project the mask with the depth.

Each pixel goes to the scene colour it is closest to once shading is allowed for (a lit surface shows its colour
scaled by a factor in ``shading``); pixels too far from every colour belong to nothing. The decision is tabulated
once per palette over RGB quantised to 6 bits per channel, so a frame costs one lookup per pixel. An object's mask
is back-projected pixel by pixel with the measured depth, and its reference point is the mean of those surface
points moved ``offset`` further along the viewing ray (the visible surface is the side facing the camera).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from pydantic import Field, field_validator

from phyplan.core.options import PluginOptions
from phyplan.perception.detection import Appearance, Detection, Frame, Perception

_BITS = 6  # colour quantisation of the lookup table, bits per channel
_LUTS: dict[tuple, np.ndarray] = {}  # (palette, tolerance, shading) -> labels of every quantised colour


class ColorDetector(Perception):
    """Classical colour segmentation + depth back-projection. Reads frames only."""

    id = "color"

    class Options(PluginOptions):
        min_pixels: int = Field(4, ge=1, description="the fewest pixels an object's mask needs to count as seen")
        tolerance: float = Field(40.0, gt=0, description="how far (RGB distance) a pixel may be from its colour")
        shading: tuple[float, float] = Field(
            (0.35, 1.4), description="the factors a lit surface may scale its colour by (low, high)"
        )

        @field_validator("shading")
        @classmethod
        def _ordered(cls, shading: tuple[float, float]) -> tuple[float, float]:
            if not 0 < shading[0] < shading[1]:
                raise ValueError(f"expected 0 < low < high, got {shading}")
            return shading

    def __init__(self, **options: Any):
        o = self.Options(**options)
        self.min_pixels, self.tolerance, self.shading = o.min_pixels, o.tolerance, o.shading

    def labels(self, rgb: np.ndarray, scene: Sequence[Appearance]) -> np.ndarray:
        """(H, W) index into ``scene`` of each pixel's colour, -1 where it matches none."""
        lut = self._lut(tuple(tuple(a.color) for a in scene))
        q = (rgb >> (8 - _BITS)).astype(np.int32)
        return lut[(q[..., 0] << (2 * _BITS)) | (q[..., 1] << _BITS) | q[..., 2]]

    def _lut(self, colors: tuple[tuple[int, ...], ...]) -> np.ndarray:
        """The label of every quantised RGB value, for one palette (cached: a scene's palette does not change)."""
        key = (colors, self.tolerance, self.shading)
        lut = _LUTS.get(key)
        if lut is None:
            levels = (np.arange(2**_BITS, dtype=np.float32) + 0.5) * 2 ** (8 - _BITS)
            grid = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1).reshape(-1, 3)
            c = np.array(colors, dtype=np.float32).reshape(-1, 3)
            scale = np.clip(grid @ c.T / np.maximum((c**2).sum(axis=1), 1.0), *self.shading)
            resid = ((grid[:, None, :] - scale[:, :, None] * c[None]) ** 2).sum(axis=2)
            best = resid.argmin(axis=1)
            ok = resid[np.arange(len(best)), best] < self.tolerance**2
            lut = _LUTS[key] = np.where(ok, best, -1).astype(np.int16)
        return lut

    def detect(self, frame: Frame, scene: Sequence[Appearance], names: Sequence[str]) -> dict[str, Detection]:
        index = {a.name: i for i, a in enumerate(scene)}
        unknown = [n for n in names if n not in index]
        if unknown:
            raise KeyError(f"no object called {unknown} in the scene; objects are {sorted(index)}")
        # objects that share a colour cannot be told apart: each colour is matched once
        colors: dict[tuple[int, int, int], int] = {}
        for a in scene:
            colors.setdefault(_rgb(a.color), len(colors))
        palette = [Appearance(str(i), c) for c, i in colors.items()]
        labels = self.labels(frame.rgb, palette)
        cam, found = frame.camera, {}
        valid = np.isfinite(frame.depth) & (frame.depth > cam.near) & (frame.depth < cam.far * 0.999)
        for name in names:
            look = scene[index[name]]
            mask = (labels == colors[_rgb(look.color)]) & valid
            rows, cols = np.nonzero(mask)
            if len(rows) < self.min_pixels:
                continue
            depth = frame.depth[rows, cols].astype(np.float64)
            points = cam.backproject(rows, cols, depth)
            # a pixel's footprint on a plane facing the camera grows as depth²: weighted so, the mean does not favour
            # the nearer parts of a surface that recedes (a wedge's slope) the way the image's pixel count does
            area = depth**2
            mean = (points * area[:, None]).sum(axis=0) / area.sum()
            ray = mean - cam.position
            position = mean + look.offset * ray / np.linalg.norm(ray)
            box = (int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1)
            found[name] = Detection(name, position, len(rows), box, mask)
        return found


def _rgb(color: Sequence[int]) -> tuple[int, int, int]:
    """A colour as a hashable (r, g, b) key, whatever sequence it came as."""
    r, g, b = color
    return (r, g, b)
