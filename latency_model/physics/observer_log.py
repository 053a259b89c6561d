"""The observer's record: one row per update, the accelerometer samples, the declarations.

Rows are kept in typed buffers (``array.array``: no Python object per update) and read
as numpy views without a copy. The buffers are allocated ahead, in steps, and a row is
written by index: on the observer's hot path a store is cheaper than an ``append``
(which converts the value twice and may resize the buffer every time).
"""

from __future__ import annotations

from array import array

import numpy as np

from latency_model.physics.accommodation import INVALID

__all__ = ["COLUMNS", "GROW_ROWS", "ObserverLog"]

#: Columns of :attr:`ObserverLog.rec`, in the order of a row.
COLUMNS = ("frame", "t_host_s", "dt_s", "omega_meas_rad_s", "beta_ddot_recon_rad_s2", "beta_recon_rad",
           "beta_hat_rad", "beta_dot_hat_rad_s", "estimate_s", "status")
#: Buffer type of each column: int64 frame, int8 status code, float64 the rest.
TYPECODES = ("q",) + ("d",) * (len(COLUMNS) - 2) + ("b",)
_DTYPES = {"q": np.int64, "b": np.int8, "d": np.float64}

#: The buffers grow by a sixteenth of their rows (as ``array.append`` over-allocates), and
#: by at least this many rows [-] (1024 rows: 3.2 s at the paper rig's 320 frames/s, 75 kB).
GROW_ROWS = 1024

_FRAME, _BETA_HAT, _BETA_DOT_HAT, _ESTIMATE, _STATUS = 0, 6, 7, 8, 9


class ObserverLog:
    """Every update of one observer, column by column, and its declarations.

    Parameters
    ----------
    n_channels : int
        Accelerometer channels per update (the width of :attr:`samples`).

    Attributes
    ----------
    n : int
        Rows written [-].
    capacity : int
        Rows the buffers hold before they grow [-].
    columns : tuple of array.array
        The column buffers, in :data:`COLUMNS` order. The writer of a row stores
        ``columns[c][n]`` for every column (after :meth:`grow` if ``n == capacity``), then
        increments :attr:`n` (as :meth:`append` does).
    extend_samples : callable
        Appends one update's samples [in/s²], ``n_channels`` of them.
    events : list of tuple
        Declarations, in order: ``(t_s, frame, channel, what, reason)``, ``channel`` a
        label ``"<board index>:<channel>"``, ``"hall"`` or ``"rev"`` (``"lost"`` /
        ``"unknown"`` / ``"measured"``: the 1/rev pulses), ``t_s`` the update's availability.
    """

    COLUMNS = COLUMNS

    def __init__(self, n_channels: int):
        self.n_channels = n_channels
        self.n = 0
        self.capacity = 0
        self.columns = tuple(array(t) for t in TYPECODES)
        self._samples = array("d")
        self.extend_samples = self._samples.extend
        self.events: list = []
        self.grow()

    def grow(self) -> None:
        """Room for more rows. Raises BufferError while a view of :attr:`rec` is alive
        (the views are valid until the next update)."""
        extra = max(GROW_ROWS, self.capacity // 16)
        for col in self.columns:
            col.frombytes(bytes(extra * col.itemsize))
        self.capacity += extra

    def __len__(self) -> int:
        return self.n

    def append(self, row) -> None:
        """One row, in :data:`COLUMNS` order."""
        i = self.n
        if i == self.capacity:
            self.grow()
        for col, v in zip(self.columns, row):
            col[i] = v
        self.n = i + 1

    def last_estimate(self) -> tuple[float, float] | None:
        """(β̂ [rad], β̂̇ [rad/s]) of the last row, None without rows or when it is INVALID
        (the record has the value, the control law does not)."""
        i = self.n - 1
        cols = self.columns
        if i < 0 or cols[_STATUS][i] == INVALID:
            return None
        return cols[_BETA_HAT][i], cols[_BETA_DOT_HAT][i]

    def amend_last(self, frame: int, beta_rad: float, beta_dot_rad_s: float, t_avail: float) -> bool:
        """Replace the last row's estimate and availability, if it is ``frame``'s.

        Parameters
        ----------
        frame : int
            The frame the values are of.
        beta_rad, beta_dot_rad_s : float
            The estimate as delivered [rad], [rad/s].
        t_avail : float
            When it is available [s].

        Returns
        -------
        bool
            Whether the last row was ``frame``'s (and so was amended).
        """
        i = self.n - 1
        cols = self.columns
        if i < 0 or cols[_FRAME][i] != frame:
            return False
        cols[_BETA_HAT][i], cols[_BETA_DOT_HAT][i], cols[_ESTIMATE][i] = beta_rad, beta_dot_rad_s, t_avail
        return True

    @property
    def rec(self) -> dict[str, np.ndarray]:
        """Every update so far, column by column (see :data:`COLUMNS`): numpy arrays
        (int64 ``frame``, int8 ``status`` (codes of
        :data:`~latency_model.physics.accommodation.STATUS`), float64 the rest) that are
        views of the buffers, valid until the next update."""
        n = self.n
        return {k: np.frombuffer(c, dtype=_DTYPES[c.typecode])[:n] for k, c in zip(COLUMNS, self.columns)}

    @property
    def samples(self) -> np.ndarray:
        """Accelerometer values of every update, (updates, channels) [in/s²] (NaN
        without an estimate): a view, valid until the next update."""
        buf = self._samples
        if not len(buf):
            return np.zeros((0, self.n_channels))
        return np.frombuffer(buf, dtype=np.float64).reshape(-1, self.n_channels)
