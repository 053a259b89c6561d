"""Sensors: accelerometers on the boards and Hall-effect channels on the hub.

Each channel is evaluated at its own sample instant, as the timing model gives it, from
the flap model's state at that instant.

**Accelerometer, out-of-plane (normal) axis** — the paper's matrix (DESIGN.md §3.2), with
the hub's specific force ``a = a_z + g`` (up +, gravity included) and the body-rate term
``H = 2Ω(p cos ψ − q sin ψ) + ṗ sin ψ + q̇ cos ψ``:

    shaft-mounted board:  s(r) = a − r H
    blade board:          s(r) = a − r H + (r − e) β̈ + r Ω² β

so that ``{A B C D} = M {a, −H, β̈, Ω²β}`` with rows ``[1, r, 0, 0]`` and ``[1, r, r − e, r]``.

**Other axes** (they set the packet size; a simple model, documented here):

* radial (outward +): ``−r Ω²`` on the shaft; ``−r Ω² − (r − e) β̇² + a β`` on the blade;
* chordwise (direction of rotation +): ``r Ω̇`` on the shaft; ``r Ω̇ + 2 Ω (r − e) β β̇`` on the
  blade.

Axis order within one accelerometer: ``(radial, chordwise, normal)`` for 3 axes,
``(chordwise, normal)`` for 2, ``(normal)`` for 1.

**Imperfections** (all off by default except the A/D): bias [g], white noise [g RMS],
scale error [-], misalignment of the normal axis toward the radial one [deg] (which
leaks the large centripetal term), and the A/D: ``bits`` of resolution over ``±range``,
saturating at the ends. Samples are counts in the packet.

**Hub channels** (Hall-effect), in order: flap and root pitch of each blade, the 1/rev
toggle (high on even revs), shaft pitch attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.physics.flap import G_IN_S2, body_term
from latency_model.physics.inputs import Zero

AXES = {1: ("normal",), 2: ("chordwise", "normal"), 3: ("radial", "chordwise", "normal")}

#: Largest difference between a predicted and an actual sample start [s] (:class:`AheadCache`).
TOL_S = 1e-11


class Adconv:
    """Counts from a physical value: ``bits`` over ``±full_scale``, offset binary, saturating.

    Parameters
    ----------
    bits : int
        Resolution [bit].
    full_scale : float
        The value at the top of the range (the physical unit, e.g. rad for the Hall channels).
    """

    def __init__(self, bits: int, full_scale: float):
        self.bits = bits
        self.mid = 1 << (bits - 1)
        self.top = (1 << bits) - 1
        self.full_scale = full_scale
        self.lsb = full_scale / self.mid

    def counts(self, v: np.ndarray) -> np.ndarray:
        c = np.rint(v / self.lsb) + self.mid
        return np.minimum(np.maximum(c, 0), self.top).astype(np.int64)  # np.clip's numbers


class BoardSensors:
    """The accelerometer channels of one board.

    Parameters
    ----------
    board : latency_model.scenario.Board
        Mount, stations [in] and axes of the board.
    blade_index : int
        The board's blade, 0-based.
    sens : latency_model.scenario.Sensors
        A/D bits, ranges [g] and imperfections (bias and noise [g], scale error [-],
        misalignment [deg]).
    hinge_in : float
        True flap hinge offset e [in].
    """

    def __init__(self, board, blade_index: int, sens, hinge_in: float):
        self.board = board
        self.blade = blade_index
        self.on_blade = board.mount == "blade"
        axes = AXES[board.axes]
        self.stations = np.repeat(np.asarray(board.stations_in, dtype=float), len(axes))
        self.axis = np.tile(np.array(axes), len(board.stations_in))
        self.normal_idx = np.nonzero(self.axis == "normal")[0]
        self.is_normal = self.axis == "normal"
        self.is_radial = self.axis == "radial"
        self.e = hinge_in
        self.arm = self.stations - hinge_in  # distance from the hinge, r - e [in]
        g = G_IN_S2
        fs = np.where(self.axis == "radial", sens.radial_range_g, sens.range_g) * g
        self.lsb = fs / (1 << (sens.adc_bits - 1))
        self.mid = 1 << (sens.adc_bits - 1)
        self.top = (1 << sens.adc_bits) - 1
        self.bias = sens.bias_g * g
        self.noise = sens.noise_g * g
        self.scale = 1.0 + sens.scale_error
        d = math.radians(sens.misalignment_deg)
        self.cos_d, self.sin_d = math.cos(d), math.sin(d)


@dataclass(frozen=True, kw_only=True)
class SensorSpec:
    """What the sensors are, as data (made by :func:`latency_model.hardware.sensor_spec`).

    Attributes
    ----------
    sensors : latency_model.scenario.Sensors
        A/D, ranges and imperfections.
    boards : tuple of latency_model.scenario.Board
        The accelerometer boards, in polling order (mount, blade, stations, axes).
    hinge_offset_in : float
        True flap hinge offset [in].
    n_blades : int
        Blades of the rotor [-].
    gravity : bool
        1 g in the accelerometers.
    pulse_azimuth_rad : float
        Blade-1 azimuth of the 1/rev pulse [rad].
    hub_channels : int
        Channels of the hub's A/D [-] (at least ``2 n_blades + 2``).
    """

    sensors: object
    boards: tuple
    hinge_offset_in: float
    n_blades: int
    gravity: bool
    pulse_azimuth_rad: float
    hub_channels: int


class SensorModel:
    """Physical values and counts of every channel, at the instants the A/D gives.

    Implements the signal-source interface of the timing model: ``hub_counts`` and
    ``board_counts`` return the counts that go into the packets, and store the exact
    sampled values (before the A/D) in the frame record.

    Parameters
    ----------
    spec : SensorSpec
    flap : latency_model.physics.flap.FlapModel
        The flap state at the sample instants.
    inputs : latency_model.physics.inputs.RotorInputs
        Hub heave [in/s²], shaft rates [rad/s] and pitch [rad].
    rotor_speed : latency_model.rotor_speed.RotorSpeed
        Ω [rad/s], Ω̇ [rad/s²] and ψ [rad] at any instant.
    rng : numpy.random.Generator
        The run's generator (sensor noise).

    Attributes
    ----------
    int_counts : bool
        True: every count :meth:`hub_counts` and :meth:`board_counts` return is a Python
        ``int`` (a list made by ``ndarray.tolist()`` of integer counts), so a consumer that
        checks what a packet field holds needs to check only their range
        (:meth:`count_range` gives it).
    """

    int_counts = True

    def __init__(self, spec: SensorSpec, *, flap, inputs, rotor_speed, rng: np.random.Generator):
        self.spec = spec
        self.flap = flap
        self.inputs = inputs
        self.rs = rotor_speed
        self.rng = rng
        s = spec.sensors
        self.e = spec.hinge_offset_in
        self.nb = spec.n_blades
        self.g = G_IN_S2 if spec.gravity else 0.0
        self.boards = [BoardSensors(b, b.blade - 1, s, self.e) for b in spec.boards]
        self._board_noise = [bs.noise for bs in self.boards]  # white noise of each board [in/s² RMS]
        self.blade_offsets = 2.0 * math.pi * np.arange(self.nb) / self.nb
        self.pulse = spec.pulse_azimuth_rad
        self.hall = Adconv(s.adc_bits, math.radians(s.hall_range_deg))
        self.hall_noise = math.radians(s.hall_noise_deg)
        n_hub = spec.hub_channels
        if n_hub < 2 * self.nb + 2:
            raise ValueError(f"hub.channels = {n_hub}: the flap model needs 2 x blades + 2 = {2 * self.nb + 2}")
        self.n_hub = n_hub
        self._hub_blades: dict = {}  # hub_values: the blade of each flap channel's instant, by count
        end = flap.n_steps * flap.h - 2 * flap.h
        self._ahead = [AheadCache(self.hub_values, [0.0] * n_hub, end, self.hall.counts,
                                  prepare=self._hub_prepare)] + [
            AheadCache(lambda T, i=i: self.board_values(i, T), [0.0] * b.channels, end,
                       lambda v, i=i: self.board_counts_of(i, v),
                       prepare=self._board_prepare if bs.on_blade else None)
            for i, (b, bs) in enumerate(zip(spec.boards, self.boards))]

    def count_range(self, node: int) -> tuple[int, int]:
        """The range every count of a node lies in: its A/D's, 0 to the full count
        (the counts saturate there) [count].

        Parameters
        ----------
        node : int
            0 the hub, 1.. the boards.

        Returns
        -------
        (lo, hi) : tuple of int
            The lowest and highest count that :meth:`hub_counts` (node 0) or
            :meth:`board_counts` (board ``node - 1``) returns, for every channel of the node [count].
        """
        return 0, self.hall.top if node == 0 else self.boards[node - 1].top

    def no_lookahead(self) -> None:
        """Evaluate each sample when it is taken, never a predicted batch of later ones (a
        closed loop: the flap state ahead of the present is not decided yet)."""
        for ahead in self._ahead:
            ahead.max_batch = ahead.batch = 1

    def set_offsets(self, node: int, offsets_s) -> None:
        """The A/D channel offsets of a node.

        Parameters
        ----------
        node : int
            0 the hub, 1.. the boards.
        offsets_s : sequence of float
            Each channel's sample instant after the node's sample start [s].
        """
        self._ahead[node].offsets = np.asarray(offsets_s, dtype=float)

    # -- the flap model's integration ahead of a batch (AheadCache.prepare) ---------------
    def _hub_prepare(self, T: np.ndarray) -> None:
        """Let the flap model integrate as far as :meth:`hub_values` of all the instants
        ``T`` (m, n_hub) [s] would, in the same order: the flap channels' state, then the
        shaft pitch attitude channel."""
        nb = self.nb
        self.flap.ensure(float(T[:, 0: 2 * nb: 2].max()))
        self.flap.ensure_each(T[:, 2 * nb + 1])

    def _board_prepare(self, T: np.ndarray) -> None:
        """Let the flap model integrate as far as :meth:`board_values` of a blade board at
        all the instants ``T`` (m, n_channels) [s] would."""
        self.flap.ensure(float(T.max()))

    # -- physical values (vectorised over many sample starts) ---------------------------
    def board_values(self, index: int, T: np.ndarray) -> np.ndarray:
        """Value of each channel of a board at its sample instants.

        Parameters
        ----------
        index : int
            The board, 0-based.
        T : numpy.ndarray
            Sample instants (m, n_channels) [s].

        Returns
        -------
        numpy.ndarray
            (m, n_channels) accelerations [in/s²], with bias, scale and misalignment but
            before noise and the A/D.
        """
        bs = self.boards[index]
        T = np.atleast_2d(T)
        r = bs.stations
        om = np.asarray(self.rs.omega(T), dtype=float)
        psi = np.asarray(self.rs.psi(T), dtype=float) + self.blade_offsets[bs.blade]
        a = self.inputs.hub_heave.value(T) + self.g
        if isinstance(self.inputs.roll_rate, Zero) and isinstance(self.inputs.pitch_rate, Zero):
            # Without shaft rates H is an exact ±0 (each of its terms a product with an exact
            # zero), and ``a - r * H`` is ``a`` (which is never -0: ``x + g`` with g >= +0).
            normal = a
        else:
            H = body_term(self.inputs, om, psi, T)
            normal = a - r * H
        r_om2 = r * om * om  # r Ω² [in/s²]
        radial = -r_om2  # the same numbers as -r * om * om (IEEE products are sign-symmetric)
        chord = r * np.asarray(self.rs.omega_dot(T), dtype=float)
        if bs.on_blade:
            beta, beta_dot, beta_ddot = (x.reshape(T.shape) for x in self.flap.state(T.ravel(), bs.blade))
            x = bs.arm
            normal = normal + x * beta_ddot + r_om2 * beta
            radial = radial - x * beta_dot * beta_dot + a * beta
            chord = chord + 2.0 * om * x * beta * beta_dot
        v = np.where(bs.is_normal, bs.cos_d * normal + bs.sin_d * radial, np.where(bs.is_radial, radial, chord))
        return bs.scale * v + bs.bias

    def board_counts_of(self, index: int, v: np.ndarray) -> np.ndarray:
        """A/D counts of board values.

        Parameters
        ----------
        index : int
            The board, 0-based.
        v : numpy.ndarray
            Values of its channels [in/s²].

        Returns
        -------
        numpy.ndarray of int64
            Counts, offset binary, saturating at 0 and the full count.
        """
        bs = self.boards[index]
        return np.minimum(np.maximum(np.rint(v / bs.lsb) + bs.mid, 0), bs.top).astype(np.int64)  # np.clip's numbers

    def hub_values(self, T: np.ndarray) -> np.ndarray:
        """Hub channel values at the instants ``T`` (m, n_hub): flap and pitch of each blade
        [rad], the 1/rev toggle (near ± full scale), shaft pitch attitude [rad]."""
        T = np.atleast_2d(T)
        nb = self.nb
        out = np.zeros(T.shape)
        tf = T[:, 0: 2 * nb: 2]
        tp = T[:, 1: 2 * nb: 2]
        blades = self._hub_blades.get(tf.size)
        if blades is None:  # the blade of each element of tf.ravel()
            blades = self._hub_blades[tf.size] = np.arange(tf.size) % nb
        out[:, 0: 2 * nb: 2] = self.flap.state(tf.ravel(), blades, accel=False)[0].reshape(tf.shape)
        psi_p = np.asarray(self.rs.psi(tp), dtype=float) + self.blade_offsets
        inp = self.inputs
        out[:, 1: 2 * nb: 2] = (inp.collective.value(tp) + inp.lateral_cyclic.value(tp) * np.cos(psi_p)
                                + inp.longitudinal_cyclic.value(tp) * np.sin(psi_p)
                                + self.flap.extra_pitch(tp, np.arange(nb)))  # closed-loop pitch, or 0
        tt = T[:, 2 * nb]
        rev = np.floor((np.asarray(self.rs.psi(tt), dtype=float) - self.pulse) / (2 * math.pi) + 1e-12)
        out[:, 2 * nb] = np.where(rev % 2 == 0, self.hall.full_scale * 0.999, -self.hall.full_scale)
        if isinstance(inp.pitch_rate, Zero):
            # Without a pitch rate the attitude is an exact +0 at every step (the integral of
            # exact zeros) and between them ((1 - s) 0 + s 0), as ``out`` holds already: only
            # the integration it asks for.
            self.flap.ensure_each(T[:, 2 * nb + 1])
        else:
            out[:, 2 * nb + 1] = self.flap.pitch_attitudes(T[:, 2 * nb + 1])
        return out

    # -- the signal-source interface of the timing model ----------------------------------
    def hub_counts(self, rec, start_s: float, offsets_s) -> list[int]:
        """Counts of the hub's channels for one frame (the signal-source interface).

        Parameters
        ----------
        rec : object
            The frame record; its ``values[0]`` gets the exact sampled values.
        start_s : float
            The hub's sample start [s].
        offsets_s : sequence of float
            Channel offsets [s]; not read (those given to :meth:`set_offsets` apply).

        Returns
        -------
        list of int
            One count per hub channel.
        """
        if not self.hall_noise:
            v, counts = self._ahead[0].sample(start_s)
            rec.values[0] = v
            return counts
        v = self._ahead[0].get(start_s).copy()
        v[: 2 * self.nb] += self.hall_noise * self.rng.standard_normal(2 * self.nb)
        rec.values[0] = v
        return self.hall.counts(v).tolist()

    def board_counts(self, index: int, rec, start_s: float, offsets_s) -> list[int]:
        """Counts of a board's channels for one frame (the signal-source interface).

        Parameters
        ----------
        index : int
            The board, 0-based.
        rec : object
            The frame record; its ``values[index + 1]`` gets the exact sampled values [in/s²].
        start_s : float
            The board's sample start [s].
        offsets_s : sequence of float
            Channel offsets [s]; not read (those given to :meth:`set_offsets` apply).

        Returns
        -------
        list of int
            One count per channel.
        """
        noise = self._board_noise[index]
        if not noise:
            v, counts = self._ahead[index + 1].sample(start_s)
            rec.values[index + 1] = v
            return counts
        v = self._ahead[index + 1].get(start_s)
        v = v + noise * self.rng.standard_normal(v.shape)
        rec.values[index + 1] = v
        return self.board_counts_of(index, v).tolist()


class AheadCache:
    """Sensor values computed ahead, in vectorised batches, for predicted sample starts.

    The timeline samples a node at regularly spaced starts almost always. When asked for
    the values at ``start``, the cache serves the next predicted row if its start agrees
    with ``start`` to :attr:`TOL_S`; otherwise it predicts a new run of starts from the
    recent spacing. The inputs are open-loop functions of time, so values computed ahead
    are the values at those instants; a prediction that misses only costs a new batch.
    This is purely a speed-up: the values are those at the sample instants to within
    ``TOL_S``.

    The rows of a predicted run are evaluated in blocks, as they are reached: first as
    many as the last run served (a run usually ends at the same place in the rev, the
    longer last sample of a rev), then the rest if the run holds. The evaluation is
    row by row the same, so a row's values do not depend on the block it is in; only
    the work on rows never served is saved. ``prepare``, if given, is called with all
    the run's instants (n, n_channels) before its first block: the sensors let the flap
    model integrate as far as evaluating the whole run at once would (its integration
    blocks, and so its numbers, depend on how far it is first asked to look).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(T) -> values`` at instants ``T`` (m, n_channels) [s].
    offsets_s : sequence of float
        Each channel's instant after a sample start [s].
    horizon_s : float
        No start is predicted past this [s] (the end of the flap model).
    counts : callable, optional
        ``counts(values) -> counts`` (the A/D), evaluated with the values.
    max_batch : int
        Most starts predicted at once [-].
    prepare : callable, optional
        Called with all of a run's instants (n, n_channels) [s] before its first block (above).
    """

    #: Largest difference between a predicted and an actual sample start [s].
    TOL_S = TOL_S

    def __init__(self, evaluate, offsets_s, horizon_s: float, counts=None, max_batch: int = 256,
                 prepare=None):
        self.evaluate = evaluate
        self.to_counts = counts
        self.prepare = prepare
        self._counts: list = []
        self._samples: list = []  # (values row, counts row) of each evaluated predicted start
        self.horizon_s = horizon_s
        self.offsets = np.asarray(offsets_s, dtype=float)
        self.max_batch = max_batch
        self.batch = 32
        self.starts = np.zeros(0)
        self.values = np.zeros((0, self.offsets.size))  # the last block evaluated
        self._T = self.values  # the instants of the current run (n, n_channels) [s]
        self._starts: list[float] = []
        self._served = None  # rows the last run served before it missed
        self.i = 0
        self.last = None
        self.gap = None
        self._odd = False  # the last gap broke the spacing once
        self.batches = 0

    @property
    def offsets(self) -> np.ndarray:
        """Each channel's instant after a sample start [s] (n_channels,)."""
        return self._offsets

    @offsets.setter
    def offsets(self, offsets_s) -> None:
        self._offsets = np.asarray(offsets_s, dtype=float)
        self._last_offset_s = self._offsets.max() if self._offsets.size else 0.0  # (the prediction horizon, once)

    def get(self, start: float) -> np.ndarray:
        """The values of the row at ``start`` (n_channels,)."""
        return self.sample(start)[0]

    def sample(self, start: float) -> tuple:
        """The values (n_channels,) and the A/D counts (list, empty without ``counts``)
        of the row at ``start``."""
        i = self.i
        starts = self._starts
        if i < len(starts) and abs(starts[i] - start) <= TOL_S:
            if i == len(self._samples):
                self._evaluate(len(starts))  # the run holds beyond the first block
            self.i = i + 1
            # _note(start), inline (the path taken for nearly every sample)
            last = self.last
            if last is not None:
                g = start - last
                gap = self.gap
                if gap is None or abs(g - gap) <= TOL_S or self._odd:
                    self.gap = g
                    self._odd = False
                else:
                    self._odd = True
            self.last = start
            return self._samples[i]
        self._predict(start)
        return self._samples[0]

    def _predict(self, start: float) -> None:
        """A new run of predicted starts from ``start``, and its first block of rows."""
        i = self.i
        if i >= self.starts.size:
            self.batch = min(self.max_batch, self.batch * 2)  # predictions held: look further
        elif i < 2:
            self.batch = max(1, self.batch // 4)  # predictions keep failing: look less far
        if self.starts.size:
            self._served = i
        gap = self.gap
        if gap is None and self.last is not None:
            gap = start - self.last
        n = self.batch if gap and gap > 0 else 1
        if n > 1:
            # Never predict past the end of the flap model.
            n = max(1, min(n, int((self.horizon_s - start - self._last_offset_s) / gap) + 1))
        self.starts = start + gap * np.arange(n) if n > 1 else np.array([start])
        self._T = self.starts[:, None] + self.offsets
        self._starts = self.starts.tolist()  # the same doubles, as Python floats
        self._samples = []
        self.batches += 1
        if n > 1:
            if self.prepare is not None:
                self.prepare(self._T)
            first = min(n, self._served) if self._served else n
        else:
            first = 1
        self._evaluate(first)
        self.i = 1
        self._note(start)

    def _evaluate(self, stop: int) -> None:
        """Evaluate the current run's rows up to ``stop`` (exclusive)."""
        done = len(self._samples)
        self.values = values = self.evaluate(self._T[done:stop])
        rows = list(values)
        if self.to_counts is not None:
            self._counts = self.to_counts(values).tolist()
            self._samples.extend(zip(rows, self._counts))
        else:
            self._counts = []
            self._samples.extend((v, []) for v in rows)

    def counts_row(self) -> list[int]:
        """A/D counts of the row :meth:`get` returned last (noise-free channels)."""
        return self._samples[self.i - 1][1]

    def _note(self, start: float) -> None:
        if self.last is not None:
            g = start - self.last
            # Keep the regular spacing through one odd gap (the longer last sample of a rev).
            if self.gap is None or abs(g - self.gap) <= TOL_S or self._odd:
                self.gap = g
                self._odd = False
            else:
                self._odd = True
        self.last = start
