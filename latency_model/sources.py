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
        The run's generator (built from the scenario's seed); draws are in blocks of
        4096 frames per node, so the counts depend on the seed only.
    n_hub : int
        Hub channels [-].
    n_boards : list of int
        Items per board, in polling order [-].
    bits : int
        A/D resolution [bit]; counts lie in 0 .. 2**bits - 1. Default 12.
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
        """Counts of the hub's channels for one frame.

        Parameters
        ----------
        rec : FrameRecord
            The frame (unused: random counts do not depend on it; the physics source
            with the same interface reads it).
        start_s : float
            A/D start instant [s] (unused here).
        offsets_s : sequence of float
            Each channel's conversion instant after ``start_s`` [s] (unused here).

        Returns
        -------
        list of int
            One count per hub channel, 0 to ``2**bits - 1``.
        """
        return self._next(0)

    def board_counts(self, index: int, rec, start_s: float, offsets_s) -> list[int]:
        """Counts of one board's channels for one frame.

        Parameters
        ----------
        index : int
            Board index in polling order, 0-based.
        rec : FrameRecord
            The frame (unused here, as in :meth:`hub_counts`).
        start_s : float
            A/D start instant [s] (unused here).
        offsets_s : sequence of float
            Each channel's conversion instant after ``start_s`` [s] (unused here).

        Returns
        -------
        list of int
            One count per item of the board, 0 to ``2**bits - 1``.
        """
        return self._next(index + 1)
