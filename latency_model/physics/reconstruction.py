"""The observer's reconstruction: β̈ and Ω²β from the out-of-plane accelerometers.

The samples ``s`` of the normal-axis accelerometers solve ``s = M {a_hub, a_Coriolis/length,
β̈, Ω²β}`` with rows ``[1, r, 0, 0]`` (shaft board) and ``[1, r, r − e, r]`` (blade board)
(McKillip & Keller 2011, the sensor matrix; :mod:`latency_model.physics.sensors` makes the
samples from the same matrix). The rows are built from the *assumed* sensor stations and
hinge offset, which may differ from the true ones (the paper's 0.1 in error on the outermost
sensor, its Figure 14). With more than four sensors the solution is least squares. Mode
``no_coriolis`` neglects the hub and Coriolis terms and solves the blade sensors for
``{β̈, Ω²β}`` alone (the paper's Figure 15 case).

With failed channels the reconstruction re-solves from the channels that remain, or falls
back to the hub's Hall flap angle (:func:`~latency_model.physics.accommodation.choose_solution`
and its :class:`~latency_model.physics.accommodation.Solution`, applied here).
"""

from __future__ import annotations

import math
from operator import mul

import numpy as np

from latency_model.physics.accommodation import HALL, NOMINAL, Solution, choose_solution

__all__ = ["MODES", "Reconstruction", "reconstruction_matrix"]

#: Reconstruction modes: the paper's full matrix, or the blade sensors alone.
MODES = ("full", "no_coriolis")


def reconstruction_matrix(stations_in, on_blade, hinge_in: float, mode: str):
    """The sensor matrix of the reconstruction and the unknowns it must determine.

    Parameters
    ----------
    stations_in : sequence of float
        Stations of the accelerometers, one per channel [in].
    on_blade : sequence of bool
        Whether each is on the blade (else on the shaft).
    hinge_in : float
        Hinge offset e [in].
    mode : {"full", "no_coriolis"}

    Returns
    -------
    M : numpy.ndarray
        ``"full"``: (n, 4) rows ``[1, r, on·(r − e), on·r]`` [-, in, in, in] on the unknowns
        ``{a_hub, a_Coriolis/length, β̈, Ω²β}``; ``"no_coriolis"``: (n_blade, 2) rows
        ``[r − e, r]`` of the blade channels on ``{β̈, Ω²β}``.
    keep : numpy.ndarray of int
        The channels the rows belong to (all, or the blade ones).
    need : int
        Unknowns to determine (4 or 2).

    Examples
    --------
    >>> M, keep, need = reconstruction_matrix([1.1, 1.9, 6.85, 7.75], [False, False, True, True], 1.3, "full")
    >>> M[2].tolist(), need
    ([1.0, 6.85, 5.55, 6.85], 4)
    """
    r = np.array([float(x) for x in stations_in])
    ob = np.array([bool(x) for x in on_blade])
    if mode == "full":
        M = np.column_stack([np.ones_like(r), r, np.where(ob, r - hinge_in, 0.0), np.where(ob, r, 0.0)])
        return M, np.arange(r.size), 4
    if mode == "no_coriolis":
        sel = np.nonzero(ob)[0]
        return np.column_stack([r[sel] - hinge_in, r[sel]]), sel, 2
    raise ValueError(f"observer.mode = {mode!r}: allowed 'full', 'no_coriolis'")


class Reconstruction:
    """The filter's inputs β̈_r and β_r Ω² of one blade, from its accelerometers.

    Parameters
    ----------
    sensor_boards : list of (int, BoardSensors)
        The boards whose accelerometers it uses, as (board index, board), in scenario
        order (``normal_idx``, ``stations`` [in], ``lsb`` [in/s² per count], ``mid``,
        ``top`` [count], ``on_blade``).
    mode : {"full", "no_coriolis"}
    hinge_in : float
        Hinge offset the reconstruction assumes [in].
    assumed_stations_in : sequence of float, optional
        Stations it assumes, one per normal channel of the boards (None: the true ones) [in].
    ideal_adc : bool
        Take the exact sampled values instead of the decoded counts.
    hall_mid : int
        Mid-scale count of the hub's Hall channels [count].
    hall_lsb_rad : float
        One count of the Hall channels [rad] (the last-resort flap-angle input).
    blade : int
        The blade (1..), for the messages.

    Attributes
    ----------
    channels : list of (int, int, float, int)
        The channels used, as (board index, channel, LSB [in/s²], A/D mid count).
    stations_in, on_blade : list
        Their assumed stations [in] and mounts.
    M, Minv : numpy.ndarray
        The sensor matrix (:func:`reconstruction_matrix`) and its pseudo-inverse.
    nominal : Solution
        Every channel, the rows of ``Minv`` for β̈ and Ω²β.
    tops : list of int
        Full count of each channel (its upper rail) [count].
    labels : list of str
        ``"<board index>:<channel>"`` of each channel.
    """

    def __init__(self, sensor_boards, *, mode: str, hinge_in: float, assumed_stations_in=None,
                 ideal_adc: bool, hall_mid: int, hall_lsb_rad: float, blade: int = 1):
        chans, rows, stations_true, tops = [], [], [], []
        for bi, bs in sensor_boards:
            for ch in bs.normal_idx:
                chans.append((bi, int(ch), float(bs.lsb[ch]), bs.mid))
                stations_true.append(float(bs.stations[ch]))
                rows.append(bs.on_blade)
                tops.append(bs.top)
        if assumed_stations_in is not None:
            if len(assumed_stations_in) != len(stations_true):
                raise ValueError(f"observer.assumed_stations_in has {len(assumed_stations_in)} entries; "
                                 f"the observer uses {len(stations_true)} accelerometers "
                                 f"(true stations {stations_true})")
            stations = [float(x) for x in assumed_stations_in]
        else:
            stations = stations_true
        M, keep, need = reconstruction_matrix(stations, rows, hinge_in, mode)
        if M.shape[0] < need or np.linalg.matrix_rank(M) < need:
            raise ValueError(f"observer.mode = {mode!r}: the accelerometers on blade {blade} "
                             f"(shaft-mounted and blade-mounted) do not determine the {need} unknowns")
        self.mode = mode
        self.hinge_in = hinge_in
        self.ideal_adc = ideal_adc
        self.hall_mid = hall_mid
        self.hall_lsb_rad = hall_lsb_rad
        self.channels = [chans[i] for i in keep]
        self.stations_in = [stations[i] for i in keep]
        self.on_blade = [bool(rows[i]) for i in keep]
        self.tops = [tops[i] for i in keep]
        self.labels = [f"{bi}:{ch}" for bi, ch, _, _ in self.channels]
        self.M = M
        self.Minv = np.linalg.pinv(M)
        i_bdd, i_om2b = (2, 3) if mode == "full" else (0, 1)
        nc = len(self.channels)
        self.nominal = Solution(NOMINAL, tuple(range(nc)), tuple(float(x) for x in self.Minv[i_bdd]),
                                tuple(float(x) for x in self.Minv[i_om2b]), (1 << nc) - 1)
        # Per channel: (board index, channel, A/D mid count, LSB [in/s²]), and the
        # (board index, channel) pairs the counts are read from.
        self._decode = [(bi, ch, mid, lsb) for bi, ch, lsb, mid in self.channels]
        self._scale = [(mid, lsb) for bi, ch, lsb, mid in self.channels]
        self.count_index = [(bi, ch) for bi, ch, _, _ in self.channels]

    def solution_without(self, failed: frozenset, hall_ok: bool, reduced_sensors: bool = True) -> Solution:
        """The reconstruction from the channels not in ``failed``
        (:func:`~latency_model.physics.accommodation.choose_solution` on this geometry).

        Parameters
        ----------
        failed : frozenset of int
            Indices into :attr:`channels` declared failed.
        hall_ok : bool
            Whether the blade's Hall flap channel may be the last resort.
        reduced_sensors : bool
            Whether to re-solve from a reduced set at all.

        Returns
        -------
        Solution
        """
        return choose_solution(self.stations_in, self.on_blade, self.hinge_in, self.mode, failed,
                               reduced_sensors, hall_ok)

    def reconstruct(self, counts, values, board_items, bad: int, sol: Solution, om: float):
        """The samples of one update and the filter's inputs from them.

        Parameters
        ----------
        counts : list of int or None
            A/D count of each channel of :attr:`channels`, then the Hall flap count [count]
            (None: the board's packet is missing).
        values : sequence of numpy.ndarray
            The exact sampled values by node (``values[board index + 1]``) [in/s²], read
            with ``ideal_adc``.
        board_items : sequence of list or None
            The boards' counts by board index (None: missing).
        bad : int
            Bit j set: channel j's sample is bad in this frame.
        sol : Solution
            The reconstruction in use (``kind`` not None).
        om : float
            Measured rotor speed Ω [rad/s] (for the Hall fallback's β Ω²).

        Returns
        -------
        samples : list of float
            Each channel's acceleration [in/s²] (NaN for a missing board).
        bdd : float
            β̈_r [rad/s²] (0 with the Hall fallback: its acceleration input).
        om2b : float
            β_r Ω² [rad/s²].
        """
        if bad:
            s = self.samples_of(values, board_items)
        elif self.ideal_adc:
            s = [float(values[bi + 1][ch]) for bi, ch, _, _ in self._decode]
        else:
            # The counts of the channels (the Hall count, last, is left out by zip).
            s = [(c - mid) * lsb for c, (mid, lsb) in zip(counts, self._scale)]
        if sol is self.nominal:
            return s, sum(map(mul, sol.bdd_row, s)), sum(map(mul, sol.om2b_row, s))
        if sol.kind == HALL:
            return s, 0.0, om * om * ((counts[-1] - self.hall_mid) * self.hall_lsb_rad)
        sub = [s[j] for j in sol.channels]
        return s, sum(map(mul, sol.bdd_row, sub)), sum(map(mul, sol.om2b_row, sub))

    def samples_of(self, values, board_items) -> list:
        """Each channel's acceleration in one update [in/s²], NaN for a missing board.

        Parameters
        ----------
        values : sequence of numpy.ndarray
            The exact sampled values by node [in/s²] (read with ``ideal_adc``).
        board_items : sequence of list or None
            The boards' counts by board index [count] (None: missing).

        Returns
        -------
        list of float
        """
        return [math.nan if board_items[bi] is None else
                (float(values[bi + 1][ch]) if self.ideal_adc else (board_items[bi][ch] - mid) * lsb)
                for bi, ch, mid, lsb in self._decode]
