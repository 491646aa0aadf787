"""Points already in memory as a TIN source (tests, notebooks): the same interface as a file's."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ArraySource:
    """``points (n, 2|3)`` float64 as a source; z is 0 for 2-D points. Pickles with its array."""

    points: np.ndarray = field(repr=False)
    path: str = "<array>"
    crs: str | None = None
    bounds: tuple | None = None
    kind: str = "array"

    @property
    def count(self) -> int:
        return len(self.points)

    @property
    def decoding(self) -> bool:
        """False: reading is slicing (see ``Source.decoding``)."""
        return False

    def read(self, start: int, count: int) -> np.ndarray:
        """(count, 3) float64 rows ``start .. start + count - 1``."""
        part = np.asarray(self.points[start : start + count], np.float64)
        if part.shape[1] == 2:
            part = np.column_stack([part, np.zeros(len(part))])
        return np.ascontiguousarray(part)
