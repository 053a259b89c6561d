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

import numpy as np

from .flap import G_IN_S2, body_term

AXES = {1: ("normal",), 2: ("chordwise", "normal"), 3: ("radial", "chordwise", "normal")}


class Adconv:
    """Counts from a physical value: ``bits`` over ``±full_scale``, offset binary, saturating."""

    def __init__(self, bits: int, full_scale: float):
        self.bits = bits
        self.mid = 1 << (bits - 1)
        self.top = (1 << bits) - 1
        self.full_scale = full_scale
        self.lsb = full_scale / self.mid

    def counts(self, v: np.ndarray) -> np.ndarray:
        c = np.rint(v / self.lsb) + self.mid
        return np.clip(c, 0, self.top).astype(np.int64)

    def value(self, c) -> np.ndarray:
        """The nominal physical value of counts (what the host assumes)."""
        return (np.asarray(c, dtype=float) - self.mid) * self.lsb


class BoardSensors:
    """The accelerometer channels of one board."""

    def __init__(self, board, blade_index: int, sens, hinge_in: float):
        self.board = board
        self.blade = blade_index
        self.on_blade = board.mount == "blade"
        axes = AXES[board.axes]
        self.stations = np.repeat(np.asarray(board.stations_in, dtype=float), len(axes))
        self.axis = np.tile(np.array(axes), len(board.stations_in))
        self.normal_idx = np.nonzero(self.axis == "normal")[0]
        self.e = hinge_in
        g = G_IN_S2
        fs = np.where(self.axis == "radial", sens.radial_range_g, sens.range_g) * g
        self.full_scale = fs
        self.lsb = fs / (1 << (sens.adc_bits - 1))
        self.mid = 1 << (sens.adc_bits - 1)
        self.top = (1 << sens.adc_bits) - 1
        self.bias = sens.bias_g * g
        self.noise = sens.noise_g * g
        self.scale = 1.0 + sens.scale_error
        d = math.radians(sens.misalignment_deg)
        self.cos_d, self.sin_d = math.cos(d), math.sin(d)


class SensorModel:
    """Physical values and counts of every channel, at the instants the A/D gives.

    Implements the signal-source interface of the timing model: ``hub_counts`` and
    ``board_counts`` return the counts that go into the packets, and store the exact
    sampled values (before the A/D) in the frame record.
    """

    def __init__(self, scn, flap, inputs, rotor_speed, rng: np.random.Generator):
        self.flap = flap
        self.inputs = inputs
        self.rs = rotor_speed
        self.rng = rng
        s = scn.sensors
        self.e = scn.rotor.hinge_offset_in
        self.nb = scn.rotor.blades
        self.g = G_IN_S2 if scn.rotor.gravity else 0.0
        self.boards = [BoardSensors(b, b.blade - 1, s, self.e) for b in scn.boards]
        self.blade_offsets = 2.0 * math.pi * np.arange(self.nb) / self.nb
        self.pulse = math.radians(scn.rotor.pulse_azimuth_deg)
        self.hall = Adconv(s.adc_bits, math.radians(s.hall_range_deg))
        self.hall_noise = math.radians(s.hall_noise_deg)
        n_hub = scn.hub.channels
        if n_hub < 2 * self.nb + 2:
            raise ValueError(f"hub.channels = {n_hub}: the flap model needs 2 x blades + 2 = {2 * self.nb + 2}")
        self.n_hub = n_hub

    # -- physical values ------------------------------------------------------------------
    def board_values(self, index: int, t: np.ndarray) -> np.ndarray:
        """Measured (imperfect, not yet quantised) value of each channel of board ``index``
        at the channel instants ``t`` [in/s²]."""
        bs = self.boards[index]
        r = bs.stations
        om = np.asarray(self.rs.omega(t), dtype=float)
        psi = np.asarray(self.rs.psi(t), dtype=float) + self.blade_offsets[bs.blade]
        a = self.inputs.hub_heave.value(t) + self.g
        H = body_term(self.inputs, om, psi, t)
        normal = a - r * H
        radial = -r * om * om
        chord = r * np.asarray(self.rs.omega_dot(t), dtype=float)
        if bs.on_blade:
            beta, beta_dot, beta_ddot = self.flap.state(t, bs.blade)
            x = r - self.e
            normal = normal + x * beta_ddot + r * om * om * beta
            radial = radial - x * beta_dot * beta_dot + a * beta
            chord = chord + 2.0 * om * x * beta * beta_dot
        v = np.where(bs.axis == "normal", bs.cos_d * normal + bs.sin_d * radial,
                     np.where(bs.axis == "radial", radial, chord))
        v = bs.scale * v + bs.bias
        if bs.noise:
            v = v + bs.noise * self.rng.standard_normal(v.shape)
        return v

    def board_counts_of(self, index: int, v: np.ndarray) -> np.ndarray:
        bs = self.boards[index]
        return np.clip(np.rint(v / bs.lsb) + bs.mid, 0, bs.top).astype(np.int64)

    def hub_values(self, t: np.ndarray) -> np.ndarray:
        """Hub channel values at their instants: flap and pitch of each blade [rad], 1/rev
        toggle [rad-equivalent: 0 or full scale], shaft pitch attitude [rad]."""
        nb = self.nb
        out = np.zeros(self.n_hub)
        tf = t[: 2 * nb: 2]
        tp = t[1: 2 * nb: 2]
        out[0: 2 * nb: 2] = self.flap.state(tf, np.arange(nb))[0]
        psi_p = np.asarray(self.rs.psi(tp), dtype=float) + self.blade_offsets
        inp = self.inputs
        out[1: 2 * nb: 2] = (inp.collective.value(tp) + inp.lateral_cyclic.value(tp) * np.cos(psi_p)
                             + inp.longitudinal_cyclic.value(tp) * np.sin(psi_p))
        rev = math.floor((float(self.rs.psi(t[2 * nb])) - self.pulse) / (2 * math.pi) + 1e-12)
        out[2 * nb] = self.hall.full_scale * 0.999 if rev % 2 == 0 else -self.hall.full_scale
        out[2 * nb + 1] = self.flap.pitch_attitude(t[2 * nb + 1])
        if self.hall_noise:
            out[: 2 * nb] += self.hall_noise * self.rng.standard_normal(2 * nb)
        return out

    # -- the signal-source interface of the timing model ----------------------------------
    def hub_counts(self, rec, start_s: float, offsets_s) -> list[int]:
        t = start_s + np.asarray(offsets_s)
        v = self.hub_values(t)
        rec.values[0] = v
        return self.hall.counts(v).tolist()

    def board_counts(self, index: int, rec, start_s: float, offsets_s) -> list[int]:
        t = start_s + np.asarray(offsets_s)
        v = self.board_values(index, t)
        rec.values[index + 1] = v
        return self.board_counts_of(index, v).tolist()
