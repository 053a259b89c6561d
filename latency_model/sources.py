"""Signal sources for the A/D converters when no rotor physics is modelled.

A timing-only run still sends real bytes (so the host's parser and checkbytes are
exercised); their values are A/D counts drawn from the run's own generator.
"""

from __future__ import annotations

import numpy as np


class RandomCounts:
    """Uniform random A/D counts, drawn in blocks from the run's generator.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_hub : int
        Hub channels.
    n_boards : list of int
        Items per board.
    bits : int
        A/D resolution [bit]; counts lie in 0 .. 2**bits - 1.
    """

    _BLOCK = 4096

    def __init__(self, rng: np.random.Generator, n_hub: int, n_boards: list[int], bits: int = 12):
        self.rng = rng
        self.top = 1 << bits
        self.widths = [n_hub] + list(n_boards)
        self._blocks = [[] for _ in self.widths]

    def _next(self, j: int) -> list[int]:
        blk = self._blocks[j]
        if not blk:
            blk.extend(self.rng.integers(0, self.top, size=(self._BLOCK, self.widths[j])).tolist())
            blk.reverse()
        return blk.pop()

    def hub_counts(self, rec, start_s: float, offsets_s) -> list[int]:
        """Counts of the hub's channels for the frame ``rec`` sampled from ``start_s``."""
        return self._next(0)

    def board_counts(self, index: int, rec, start_s: float, offsets_s) -> list[int]:
        """Counts of board ``index``'s channels."""
        return self._next(index + 1)
