"""``null://``: checks and counts frames, writes nothing (benchmarks, dry runs)."""

from __future__ import annotations

import numpy as np

from .base import Output


class NullOutput(Output):
    threaded = False

    def _encode(self, frame: np.ndarray, index: int) -> None:
        pass
