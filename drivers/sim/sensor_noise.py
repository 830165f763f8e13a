"""The simulated RGB-D sensor's noise (drivers.sim.render): colour noise, depth error growing with
Z^2 with a smooth correlated field, 1 mm quantisation, holes (dropout and edges).

Banks of noise frames are made once per setting and cropped at random offsets per frame:
generating ~3 M normal samples a frame would cost more than the rest of the render. Building a
setting's banks takes ~0.2 s, so a new setting (the app's noise sliders) is built on the
caller's thread with random numbers of its own, and the renderer swaps it in between frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.camera_model import Intrinsics
from drivers.sim.depth_field import interpolate, linear_taps

FIELD_CELLS = (6, 10)     # the low-frequency depth error field, rows x columns
PAD_PX = 64               # how far a crop may shift in a bank frame
BANK_FRAMES = 3


@dataclass(frozen=True)
class NoiseSettings:
    image_noise_std: float          # colour noise, grey levels
    depth_subpixel_std: float       # disparity noise (px): sigma_Z = Z^2 s / (f b)
    depth_baseline_m: float
    depth_correlated_std: float     # low-frequency error, in units of sigma_Z
    depth_dropout: float            # fraction of pixels with no depth
    depth_edge_holes: float         # chance of a hole at a depth edge pixel
    depth_scale_m: float            # z16 units
    # Chance that a depth edge pixel left with a depth has one between its two sides' (a
    # stereo camera's "flying pixel": its matching window straddles the edge).
    depth_flying_pixels: float = 0.0


class SensorNoise:
    """One noise setting's banks and the random numbers that crop them. Used by one thread at a
    time: built on any, then only on the thread that renders."""

    def __init__(self, intr: Intrinsics, settings: NoiseSettings, rng: np.random.Generator,
                 color_bank: list[np.ndarray] | None = None):
        """color_bank: reuse one made for the same image_noise_std (read only)."""
        self.intr, self.settings, self.rng = intr, settings, rng
        h, w = intr.height + PAD_PX, intr.width + PAD_PX
        self.color_bank = color_bank if color_bank is not None else [
            (rng.normal(0, 1, (h, w, 3)) * settings.image_noise_std).astype(np.int16)
            for _ in range(BANK_FRAMES)]
        self.depth_bank = [rng.normal(0, 1, (h, w)).astype(np.float32)
                           for _ in range(BANK_FRAMES)]
        self.uniform_bank = [rng.random((h, w), dtype=np.float32) for _ in range(BANK_FRAMES)]
        # Where cv2.resize (INTER_LINEAR) takes each row and column of the coarse depth error
        # field from, when it blows it up to the frame: so that a box can be filled on its own.
        self._field_rows = linear_taps(intr.height, FIELD_CELLS[0])
        self._field_cols = linear_taps(intr.width, FIELD_CELLS[1])

    def crop(self, bank, box):
        """A box (x0, y0, x1, y1) of a randomly chosen and shifted noise frame."""
        k = int(self.rng.integers(len(bank)))
        oy, ox = (int(v) for v in self.rng.integers(0, PAD_PX, 2))
        x0, y0, x1, y1 = box
        return bank[k][oy + y0:oy + y1, ox + x0:ox + x1]

    def add_color_noise(self, color: np.ndarray, box) -> np.ndarray:
        """The box of colour with sensor noise (a new array)."""
        x0, y0, x1, y1 = box
        if self.settings.image_noise_std <= 0:
            return color[y0:y1, x0:x1].copy()
        return cv2.add(color[y0:y1, x0:x1], self.crop(self.color_bank, box), dtype=cv2.CV_8U)

    def depth_to_sensor(self, depth: np.ndarray, box) -> np.ndarray:
        """The box (x0, y0, x1, y1) of metric depth -> z16 with noise and holes (a new array)."""
        p = self.settings
        x0, y0, x1, y1 = box
        d = depth[y0:y1, x0:x1]
        k = p.depth_subpixel_std / (self.intr.fx * p.depth_baseline_m)
        # sigma_Z = k Z^2; in z16 units: Z/scale + (k/scale) Z^2 n
        # Per-pixel noise plus a smooth per-frame error field: stereo depth errors are spatially
        # correlated, so averaging over a marker does not remove them.
        coarse = self.rng.normal(0.0, p.depth_correlated_std, FIELD_CELLS).astype(np.float32)
        field = interpolate(interpolate(coarse.T, self._field_rows, y0, y1).T,
                            self._field_cols, x0, x1)
        noise = cv2.multiply(cv2.multiply(d, d), cv2.add(self.crop(self.depth_bank, box), field),
                             scale=k / p.depth_scale_m)
        raw = cv2.scaleAdd(d, 1.0 / p.depth_scale_m, noise)
        holes = self.crop(self.uniform_bank, box) < p.depth_dropout
        if p.depth_edge_holes > 0 or p.depth_flying_pixels > 0:
            # The depth gradient needs the pixels around the box too.
            h, w = depth.shape
            ex0, ey0, ex1, ey1 = max(x0 - 1, 0), max(y0 - 1, 0), min(x1 + 1, w), min(y1 + 1, h)
            inner = (slice(y0 - ey0, y0 - ey0 + (y1 - y0)), slice(x0 - ex0, x0 - ex0 + (x1 - x0)))
            around, kernel = depth[ey0:ey1, ex0:ex1], np.ones((3, 3), np.uint8)
            near, far = cv2.erode(around, kernel)[inner], cv2.dilate(around, kernel)[inner]
            edges = far - near > 0.03
            holes |= edges & (self.crop(self.uniform_bank, box) > 1.0 - p.depth_edge_holes)
            if p.depth_flying_pixels > 0:
                flying = edges & ~holes & (near > 0) & \
                    (self.crop(self.uniform_bank, box) < p.depth_flying_pixels)
                mix = self.crop(self.uniform_bank, box)[flying]
                raw[flying] = (near[flying] + mix * (far[flying] - near[flying])) / p.depth_scale_m
        # Depths are positive and below 65 m, so adding 0.5 and truncating rounds to z16 units.
        np.add(raw, 0.5, out=raw)
        out = raw.astype(np.uint16)
        np.putmask(out, holes, 0)
        return out
