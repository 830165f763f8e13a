"""Where the markers sit: each section's own marker (id k on section k's tip), and extra markers
on the tips for when a tip's own turns away from the camera (ids N, N+1, ... in order)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MarkerLayout:
    """M markers: sections (M,) int, the tip each sits on; offsets (M, 3) its centre in that tip
    frame; normals (M, 3) the unit direction it faces there. Marker m has id m."""

    sections: np.ndarray
    offsets: np.ndarray
    normals: np.ndarray

    @classmethod
    def of(cls, sections: int, offset_m, extra=()) -> MarkerLayout:
        """The sections' own markers at offset_m ((3,) for every section or (N, 3) one a
        section, facing along it), then the extra ones: (section 0-based, offset (3,), normal
        (3,)) each."""
        own = np.broadcast_to(np.asarray(offset_m, float), (sections, 3))
        offs = np.vstack([own] + [np.asarray(e[1], float)[None] for e in extra])
        dirs = np.vstack([own] + [np.asarray(e[2], float)[None] for e in extra])
        secs = np.concatenate([np.arange(sections), [int(e[0]) for e in extra]]).astype(int)
        return cls(secs, offs, dirs / np.linalg.norm(dirs, axis=1, keepdims=True))

    @property
    def count(self) -> int:
        return len(self.sections)

    def choose(self, visible: np.ndarray, sections: int, previous=None) -> np.ndarray:
        """(N,) the marker each section is read from this cycle, -1 where none is seen: its own
        if seen, else the one used last cycle if still seen, else the first extra seen."""
        out = np.full(sections, -1)
        for k in range(sections):
            mine = np.flatnonzero((self.sections == k) & np.asarray(visible, bool))
            if mine.size == 0:
                continue
            if previous is not None and previous[k] in mine and k not in mine:
                out[k] = previous[k]
            else:
                out[k] = k if k in mine else mine[0]
        return out
