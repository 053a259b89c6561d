"""Per-frame records of the timeline: a columnar store, and its table.

Every trigger the hub clock fires within the run is a row of :class:`FrameColumns`.
Components fill in their frame's cells as it moves: sample instants, the first and last
byte of every block on each link, when the host had the frame, when the estimate was
available. A run of 600 s has about 200,000 frames, so a row is a few typed columns,
not a Python object kept per frame: memory per frame is the row's bytes and nothing
else.

The columns are ``array.array`` buffers, preallocated for the frames the run is expected
to have and grown by a quarter when full (a scalar
store into one costs a third of a numpy scalar store, which matters at ~30 cell
writes per frame) and become numpy arrays without a copy at the end
(:meth:`FrameColumns.column`): the ``frames`` table shares their memory, so a long run
does not hold its timeline twice. (While a table refers to them the buffers cannot grow:
``array`` refuses to resize an exported buffer, so a stale view cannot happen.)

The handle the components pass around with a frame (as the ``tag`` of its
transmissions) is a :class:`FrameRecord`: its index and trigger time, plus the
running frame's transient state. It lives only while something in flight refers to it.
"""

from __future__ import annotations

import math
from array import array

import numpy as np

NAN = math.nan

#: Transmission kinds whose first/last byte times are columns, per board where it applies.
_TX_KINDS = ("request", "reply", "relay")


class FrameRecord:
    """The handle of one frame while it is in flight (not kept after it).

    Attributes
    ----------
    frame : int
        Row in :class:`FrameColumns` (0 = first trigger of the run).
    trigger_s : float
        Trigger instant [s].
    values : list
        Exact sampled values per node before the A/D (physics runs only), for the
        observer's ``ideal_adc`` mode; released with the handle.
    """

    __slots__ = ("frame", "trigger_s", "values")

    def __init__(self, frame: int, trigger_s: float, n_nodes: int):
        self.frame = frame
        self.trigger_s = trigger_s
        self.values: list = [None] * n_nodes

    def __repr__(self) -> str:
        return f"FrameRecord(frame={self.frame}, trigger_s={self.trigger_s!r})"


class FrameColumns:
    """The per-frame timeline, one typed column per quantity.

    Parameters
    ----------
    node_names : list of str
        ``hub`` then the boards, in polling order.
    expected_rows : int, optional
        Frames the run is expected to have: the rows allocated at first (at least
        :attr:`INITIAL_ROWS`). More are added, a quarter at a time, when needed.

    Attributes
    ----------
    n : int
        Frames so far.
    rev, k_in_rev, timeouts : array of int64
    locked, skipped : array of int8 (booleans)
    host_status : array of int8
        What the host made of the frame: 0 nothing (no hub packet), 1 complete, 2
        partial, 3 dropped stale (see :data:`~latency_model.components.host.HOST_STATUS`).
    trigger_s, hub_done_s, host_frame_s, estimate_s : array of float64 [s]
    adc_start_s : list of array of float64
        Per node: the A/D start instant [s].
    sample_cmd_s, hub_packet_s : (array, array)
        First-byte start and last-byte end of that frame's block [s].
    request_s, reply_s, relay_s : list of (array, array)
        Per board (polling order): the same for its request, reply and relayed reply [s].

    Cells not reached stay NaN (times) or 0 (counts).
    """

    #: Rows allocated at least at first, and at least added when full.
    INITIAL_ROWS = 1024

    def __init__(self, node_names: list[str], expected_rows: int | None = None):
        self.node_names = list(node_names)
        self._first_rows = max(self.INITIAL_ROWS, int(expected_rows or 0))
        self.board_names = self.node_names[1:]
        self.n = 0
        self.capacity = 0
        self.rev = array("q")
        self.k_in_rev = array("q")
        self.locked = array("b")
        self.skipped = array("b")
        self.timeouts = array("q")
        self.host_status = array("b")
        self.trigger_s = array("d")
        self.hub_done_s = array("d")
        self.host_frame_s = array("d")
        self.estimate_s = array("d")
        self.adc_start_s = [array("d") for _ in self.node_names]
        self.sample_cmd_s = (array("d"), array("d"))
        self.hub_packet_s = (array("d"), array("d"))
        nb = len(self.board_names)
        self.request_s = [(array("d"), array("d")) for _ in range(nb)]
        self.reply_s = [(array("d"), array("d")) for _ in range(nb)]
        self.relay_s = [(array("d"), array("d")) for _ in range(nb)]
        self._nan_cols = ([self.trigger_s, self.hub_done_s, self.host_frame_s, self.estimate_s]
                          + self.adc_start_s + list(self.sample_cmd_s) + list(self.hub_packet_s)
                          + [c for pair in self.request_s + self.reply_s + self.relay_s for c in pair])
        self._zero_cols = [self.rev, self.k_in_rev, self.locked, self.skipped, self.timeouts, self.host_status]

    def _grow(self) -> None:
        """Add rows to every column (new cells NaN or 0): the expected number at first,
        then a quarter more each time. (The columns grow in place: components may hold
        them.)"""
        add = max(self.capacity // 4, self.INITIAL_ROWS) if self.capacity else self._first_rows
        nan, zero = array("d", [NAN]) * add, array("b", [0]) * add
        for c in self._nan_cols:
            c.extend(nan)
        for c in self._zero_cols:
            c.extend(zero if c.typecode == "b" else array("q", [0]) * add)
        self.capacity += add

    def append(self, rev: int, k_in_rev: int, locked: bool, trigger_s: float) -> int:
        """Add the row of a new trigger (growing the columns when full).

        Parameters
        ----------
        rev : int
            Rev count of the trigger [-] (from the 1/rev edges).
        k_in_rev : int
            Sample index within its rev [-], 0 at the 1/rev edge.
        locked : bool
            The hub clock was locked to the rotor when it fired.
        trigger_s : float
            Trigger instant [s].

        Returns
        -------
        int
            The new row's frame index (0 for the first trigger of the run).
        """
        i = self.n
        if i == self.capacity:
            self._grow()
        self.n = i + 1
        self.rev[i] = rev
        self.k_in_rev[i] = k_in_rev
        self.locked[i] = locked
        self.trigger_s[i] = trigger_s
        return i

    def column(self, buf) -> np.ndarray:
        """A numpy view of the filled rows of one column (no copy)."""
        dtype = {"d": np.float64, "q": np.int64, "b": np.int8}[buf.typecode]
        return np.frombuffer(buf, dtype=dtype, count=self.n) if self.n else np.zeros(0, dtype)

    def nbytes(self) -> int:
        """Memory held by the columns [byte]."""
        cols = self._zero_cols + self._nan_cols
        return sum(c.buffer_info()[1] * c.itemsize for c in cols)


class ColumnTable:
    """Named columns of equal length, as NumPy arrays: the run's tables as the analysis
    computes with them. A ``pandas.DataFrame`` over the same memory only when one is
    asked for (:meth:`to_pandas`; the run path does not import pandas: 0.3 s and 40 MiB).

    Indexing follows the DataFrame's: ``table["name"]`` is the column (an ndarray),
    ``table[mask]`` (a boolean array) the table of the rows where ``mask`` is true, and
    ``len(table)`` the number of rows.

    A column may be *derived*: a :class:`Derived` computes it from other arrays each
    time it is read, so that it costs no memory while the run is analysed (the A/D
    instant of every channel is its node's sample start plus a constant offset: 20
    columns of the paper rig's frames table). :meth:`to_pandas` materialises them.

    A table of rows (``table[mask]``) takes each column's rows when the column is first read, and
    keeps them: the analysis reads a few columns of the tables it selects rows of. Like the table
    itself, which holds its columns without copying them, it reads the columns as they are then:
    a column changed in place before that is read changed.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray or Derived
        The columns in their order, 1-D and of one length (not copied).

    Examples
    --------
    >>> t = ColumnTable({"frame": np.arange(3), "x_s": np.array([0.5, np.nan, 1.5])})
    >>> len(t), t.columns
    (3, ['frame', 'x_s'])
    >>> t[np.isfinite(t["x_s"])]["frame"].tolist()
    [0, 2]
    """

    __slots__ = ("_cols", "_n")

    def __init__(self, columns: dict):
        self._cols = dict(columns)
        lengths = {len(v) if isinstance(v, (Derived, _Rows)) else np.shape(v)[0] for v in self._cols.values()}
        if len(lengths) > 1:
            raise ValueError(f"ColumnTable: columns of different lengths {sorted(lengths)}")
        self._n = lengths.pop() if lengths else 0

    def __getitem__(self, key):
        if isinstance(key, str):
            v = self._cols[key]
            return v() if isinstance(v, (Derived, _Rows)) else v
        mask = np.asarray(key)
        if mask.dtype != bool or mask.shape != (self._n,):
            raise TypeError(f"ColumnTable[{type(key).__name__}]: a column name, or a boolean mask of "
                            f"{self._n} rows")
        mask = mask.copy()  # the rows asked for now, whatever becomes of the caller's array
        n = int(np.count_nonzero(mask))
        return ColumnTable({k: _Rows(v, mask, n) for k, v in self._cols.items()})

    def __iter__(self):
        """The column names, in order (as a DataFrame iterates)."""
        return iter(self._cols)

    def __contains__(self, name) -> bool:
        return name in self._cols

    def __len__(self) -> int:
        return self._n

    @property
    def columns(self) -> list[str]:
        """Column names, in order."""
        return list(self._cols)

    @property
    def empty(self) -> bool:
        """No rows (as ``DataFrame.empty``)."""
        return self._n == 0

    def items(self):
        """(name, column) pairs, in order (derived columns computed)."""
        return ((k, self[k]) for k in self._cols)

    def to_pandas(self):
        """The ``pandas.DataFrame`` of these columns (sharing their memory; derived
        columns materialised)."""
        import pandas as pd

        return pd.DataFrame(dict(self.items()), copy=False)

    def __repr__(self) -> str:
        return f"ColumnTable({self._n} rows: {', '.join(self._cols)})"


def column(table, name: str) -> np.ndarray:
    """Column ``name`` of a :class:`ColumnTable` or a ``pandas.DataFrame``, as an array.

    Parameters
    ----------
    table : ColumnTable or pandas.DataFrame
        Either form of a run's table (the summaries accept both).
    name : str
        Column name.

    Returns
    -------
    numpy.ndarray
        The column, in the table's unit (``_s`` columns [s]); no copy where the table
        allows.

    Examples
    --------
    >>> column(ColumnTable({"x_s": np.array([0.5, 1.5])}), "x_s").tolist()
    [0.5, 1.5]
    """
    return np.asarray(table[name])


class Derived:
    """A column computed when read: ``base + offset`` (``base`` an array, ``offset`` a
    float), for :class:`ColumnTable`."""

    __slots__ = ("base", "offset")

    def __init__(self, base: np.ndarray, offset: float):
        self.base = base
        self.offset = offset

    def __len__(self) -> int:
        return len(self.base)

    def __call__(self) -> np.ndarray:
        return self.base + self.offset


class _Rows:
    """The rows of a column where ``mask`` is true, for :class:`ColumnTable`: taken when first read, then
    kept (``column[mask]``, the same numbers as taken at once)."""

    __slots__ = ("column", "mask", "n", "_rows")

    def __init__(self, column, mask: np.ndarray, n: int):
        self.column = column
        self.mask = mask
        self.n = n
        self._rows = None

    def __len__(self) -> int:
        return self.n

    def __call__(self) -> np.ndarray:
        if self._rows is None:
            c = self.column
            self._rows = (c() if isinstance(c, (Derived, _Rows)) else c)[self.mask]
            self.column = self.mask = None  # taken: the whole column is not held for it
        return self._rows


def frames_table(cols: FrameColumns, adc_offsets_s: list[tuple]):
    """The per-frame ``pandas.DataFrame``: :func:`frame_columns`, materialised.

    Parameters
    ----------
    cols : FrameColumns
        The run's frame columns.
    adc_offsets_s : list of tuple of float
        Per node in ``cols.node_names`` order, the instant of each channel's A/D
        conversion after the node's A/D start [s].

    Returns
    -------
    pandas.DataFrame
        The columns of :func:`frame_columns` (time columns sharing memory with ``cols``).
    """
    return frame_columns(cols, adc_offsets_s).to_pandas()


def frame_columns(cols: FrameColumns, adc_offsets_s: list[tuple]) -> ColumnTable:
    """The per-frame table (its time columns share memory with ``cols``): one row per
    trigger, row ``k`` frame ``k``.

    Parameters
    ----------
    cols : FrameColumns
        The run's frame columns. While the table refers to them they cannot grow.
    adc_offsets_s : list of tuple of float
        Per node in ``cols.node_names`` order, the instant of each channel's A/D
        conversion after the node's A/D start [s] (the ``adc_<node>_<ch>_s`` columns are
        derived from them, costing no memory).

    Returns
    -------
    ColumnTable
        The columns below.

    Columns (times in seconds of simulated time, full float64):

    * ``frame, rev, k_in_rev, locked, skipped, overrun``;
    * ``trigger_s``;
    * ``adc_<node>_<ch>_s``: sample instant of every channel of every node;
    * ``databus_sample_cmd_{start,end}_s``, ``databus_request_<board>_{start,end}_s``,
      ``databus_reply_<board>_{start,end}_s``;
    * ``slipring_hub_packet_{start,end}_s``, ``slipring_relay_<board>_{start,end}_s``;
    * ``timeouts``, ``hub_done_s``, ``host_frame_s`` (host had the whole frame),
      ``estimate_s`` (estimate available);
    * ``cycle_s`` (trigger to last slipring byte of the frame), ``latency_s``
      (trigger to estimate available);
    * ``host_status`` (int8: 0 nothing received, 1 complete, 2 partial, 3 dropped stale;
      ``host_frame_s``, ``estimate_s`` and so ``cycle_s``, ``latency_s`` are those of
      complete frames only: a partial frame's estimate time is in the observer's rows).
    """
    c = cols.column
    n = cols.n
    out: dict[str, np.ndarray] = {
        "frame": np.arange(n, dtype=np.int64),
        "rev": c(cols.rev),
        "k_in_rev": c(cols.k_in_rev),
        "locked": c(cols.locked).astype(bool),
        "skipped": c(cols.skipped).astype(bool),
        "trigger_s": c(cols.trigger_s),
    }
    for node, start, offs in zip(cols.node_names, cols.adc_start_s, adc_offsets_s):
        s = c(start)
        for ch, off in enumerate(offs):
            out[f"adc_{node}_{ch}_s"] = Derived(s, off)  # s + off, computed when read
    for kind, i in (("start", 0), ("end", 1)):
        out[f"databus_sample_cmd_{kind}_s"] = c(cols.sample_cmd_s[i])
        out[f"slipring_hub_packet_{kind}_s"] = c(cols.hub_packet_s[i])
    for j, b in enumerate(cols.board_names):
        for kind, i in (("start", 0), ("end", 1)):
            out[f"databus_request_{b}_{kind}_s"] = c(cols.request_s[j][i])
            out[f"databus_reply_{b}_{kind}_s"] = c(cols.reply_s[j][i])
            out[f"slipring_relay_{b}_{kind}_s"] = c(cols.relay_s[j][i])
    out["timeouts"] = c(cols.timeouts)
    out["hub_done_s"] = c(cols.hub_done_s)
    out["host_frame_s"] = c(cols.host_frame_s)
    out["estimate_s"] = c(cols.estimate_s)
    slip_ends = [out["slipring_hub_packet_end_s"]] + [out[f"slipring_relay_{b}_end_s"] for b in cols.board_names]
    with np.errstate(invalid="ignore"):
        # NaN-aware row maximum, as DataFrame.max(axis=1) gives (NaN only if all are NaN).
        last_slip = np.fmax.reduce(slip_ends) if len(slip_ends) > 1 else slip_ends[0].copy()
    host = out["host_frame_s"]
    out["cycle_s"] = np.where(~np.isnan(host), last_slip - out["trigger_s"], NAN)
    out["latency_s"] = out["estimate_s"] - out["trigger_s"]
    out["overrun"] = out["skipped"]
    out["host_status"] = c(cols.host_status)
    return ColumnTable(out)


#: Frames whose per-byte detail is kept by default: the first few (the timeline plot
#: draws frame 1 and its neighbours).
DEFAULT_KEEP_FRAMES = frozenset(range(8))
#: By default, also keep the first this many overruns: the skipped trigger and the frame
#: still running when it came.
DEFAULT_KEEP_OVERRUNS = 4


class Retention:
    """Which frames keep their per-byte detail (their :class:`Transmission` objects).

    Called by the links as ``retention(frame) -> bool`` once a frame's blocks are a few
    frames old, in frame order.

    Parameters
    ----------
    frames : FrameColumns
        The run's frame columns (for the skipped triggers).
    keep_frames : None, "all" or iterable of int
        ``None``: :data:`DEFAULT_KEEP_FRAMES` plus the first :data:`DEFAULT_KEEP_OVERRUNS`
        overruns (each: the skipped frame and the one before it). ``"all"``: every frame
        (memory then grows with the run, as every block is kept). A set of frame indices:
        exactly those.
    """

    def __init__(self, frames: FrameColumns, keep_frames=None):
        self.frames = frames
        self.all = isinstance(keep_frames, str)
        if self.all and keep_frames != "all":
            raise ValueError(f"keep_frames = {keep_frames!r}: allowed None, 'all' or a set of frame indices")
        self.keep = DEFAULT_KEEP_FRAMES if keep_frames is None else (
            frozenset() if self.all else frozenset(int(f) for f in keep_frames))
        self.overruns_left = DEFAULT_KEEP_OVERRUNS if keep_frames is None else 0
        self.kept: set[int] = set()
        self._last = (-1, False)

    def pinned(self, frame: int) -> bool:
        """Whether ``frame`` is kept whatever the run does (every frame, or one of the
        chosen ones); a frame that is not may still be kept for an overrun.

        Parameters
        ----------
        frame : int
            Frame index [-].

        Returns
        -------
        bool
        """
        return self.all or frame in self.keep

    def __call__(self, frame: int) -> bool:
        last_f, last_keep = self._last
        if frame == last_f:
            return last_keep
        keep = self.all or frame in self.keep or frame in self.kept
        if not keep and self.overruns_left > 0:
            sk = self.frames.skipped
            n = len(sk)
            if (frame < n and sk[frame]) or (frame + 1 < n and sk[frame + 1]):
                keep = True
                if frame + 1 < n and sk[frame + 1]:
                    self.overruns_left -= 1
                    self.kept.add(frame + 1)
        if keep:
            self.kept.add(frame)
        self._last = (frame, keep)
        return keep
