"""Rotor inputs as functions of time: pitch, shaft rates, hub heave.

Pure functions, no SimPy. Every signal gives its value and its time derivative for an
array of times, so the flap equation can use ṗ and q̇. Angles in the scenario are in
degrees; everything returned here is SI-like: radians, rad/s, rad/s², and inches/s²
for the hub acceleration (the package's length unit is the inch, as in the paper).

Signal kinds (``kind`` in the scenario):

* ``none``      0
* ``constant``  ``value``
* ``sine``      ``offset + amplitude sin(2π f t + phase)``
* ``chirp``     ``offset + amplitude sin φ(t)`` between ``start_s`` and ``start_s + duration_s``
  (0 outside), with frequency sweeping ``f0_hz -> f1_hz`` linearly or logarithmically
  (the phase of ``scipy.signal.chirp``)
* ``toggle``    a square wave between ``+amplitude`` and ``-amplitude`` that changes sign every
  ``half_period_s`` (the paper's 30 deg/s pitch rate toggling each second), with linear
  ramps of ``ramp_s`` so its derivative is finite
"""

from __future__ import annotations

import abc
import math

import numpy as np


class Signal(abc.ABC):
    """A scalar input signal. Subclasses give :meth:`value` and :meth:`rate`."""

    @abc.abstractmethod
    def value(self, t):
        """Value at the times ``t`` [s]."""

    @abc.abstractmethod
    def rate(self, t):
        """Time derivative at the times ``t`` [s]."""


# ``np.zeros(np.shape(t))`` rather than ``np.zeros_like``: the same values for any ``t``
# (a float gives a 0-d array), without ``zeros_like``'s Python-level layout handling,
# which costs more than the array itself at the sizes the sensors ask for.

class Zero(Signal):
    def value(self, t):
        return np.zeros(np.shape(t))

    def rate(self, t):
        return np.zeros(np.shape(t))


class Constant(Signal):
    def __init__(self, value: float):
        self.v = float(value)

    def value(self, t):
        return np.full(np.shape(t), self.v)

    def rate(self, t):
        return np.zeros(np.shape(t))


class Sine(Signal):
    """``offset + amplitude sin(2π f t + phase)``.

    Parameters
    ----------
    amplitude : float
        In the signal's unit (rad, rad/s or in/s²).
    freq_hz : float
        f [Hz].
    phase_rad : float
        Phase at t = 0 [rad].
    offset : float
        In the signal's unit.
    """

    def __init__(self, amplitude: float, freq_hz: float, phase_rad: float = 0.0, offset: float = 0.0):
        self.a, self.w, self.ph, self.off = float(amplitude), 2 * math.pi * freq_hz, phase_rad, offset

    def value(self, t):
        return self.off + self.a * np.sin(self.w * np.asarray(t, dtype=float) + self.ph)

    def rate(self, t):
        return self.a * self.w * np.cos(self.w * np.asarray(t, dtype=float) + self.ph)


class Chirp(Signal):
    """Frequency sweep; phase as ``scipy.signal.chirp`` (method 'linear' or 'logarithmic').

    Parameters
    ----------
    amplitude : float
        In the signal's unit (rad, rad/s or in/s²).
    f0_hz, f1_hz : float
        Frequencies at the start and the end of the sweep [Hz].
    duration_s : float
        Length of the sweep [s]; 0 outside it (but the offset).
    start_s : float
        Start of the sweep [s].
    sweep : {"linear", "log"}
    offset : float
        In the signal's unit.
    """

    def __init__(self, amplitude: float, f0_hz: float, f1_hz: float, duration_s: float, start_s: float = 0.0,
                 sweep: str = "linear", offset: float = 0.0):
        if sweep not in ("linear", "log"):
            raise ValueError(f"sweep = {sweep!r}: allowed 'linear', 'log'")
        self.a, self.f0, self.f1, self.T, self.t0, self.sweep, self.off = (
            float(amplitude), f0_hz, f1_hz, duration_s, start_s, sweep, offset)

    def _phase_freq(self, tau):
        f0, f1, T = self.f0, self.f1, self.T
        if self.sweep == "linear":
            k = (f1 - f0) / T
            return self._phase(tau), f0 + k * tau
        if f0 == f1:
            return self._phase(tau), np.full_like(tau, f0)
        ratio = (f1 / f0) ** (tau / T)
        return self._phase(tau, ratio), f0 * ratio

    def _phase(self, tau, ratio=None):
        """Phase φ(τ) [rad] at the times ``tau`` since the start [s] (``ratio``: the
        logarithmic sweep's ``(f1/f0)^(τ/T)``, if already computed)."""
        f0, f1, T = self.f0, self.f1, self.T
        if self.sweep == "linear":
            k = (f1 - f0) / T
            return 2 * math.pi * (f0 * tau + 0.5 * k * tau * tau)
        if f0 == f1:
            return 2 * math.pi * f0 * tau
        beta = T / math.log(f1 / f0)
        if ratio is None:
            ratio = (f1 / f0) ** (tau / T)
        return 2 * math.pi * beta * f0 * (ratio - 1.0)

    def value(self, t):
        tau = np.asarray(t, dtype=float) - self.t0
        inside = (tau >= 0) & (tau <= self.T)
        ph = self._phase(np.clip(tau, 0, self.T))  # the frequency is not needed here
        return self.off + np.where(inside, self.a * np.sin(ph), 0.0)

    def rate(self, t):
        tau = np.asarray(t, dtype=float) - self.t0
        inside = (tau >= 0) & (tau <= self.T)
        ph, f = self._phase_freq(np.clip(tau, 0, self.T))
        return np.where(inside, self.a * 2 * math.pi * f * np.cos(ph), 0.0)


class Toggle(Signal):
    """±amplitude, changing sign every ``half_period_s`` through a linear ramp of ``ramp_s``.

    Starts at ``+amplitude`` at ``start_s`` (0 before it); the ramps are centred on the
    switching instants ``start_s + n * half_period_s`` (n >= 1).

    Parameters
    ----------
    amplitude : float
        In the signal's unit (the paper's pitch rate: 30 deg/s, in rad/s).
    half_period_s : float
        Time between sign changes [s].
    ramp_s : float
        Length of each ramp [s], ``0 <= ramp_s < half_period_s``.
    start_s : float
        Start [s].
    """

    def __init__(self, amplitude: float, half_period_s: float, ramp_s: float, start_s: float = 0.0):
        if not 0 <= ramp_s < half_period_s:
            raise ValueError("toggle: need 0 <= ramp_s < half_period_s")
        self.a, self.hp, self.r, self.t0 = float(amplitude), half_period_s, ramp_s, start_s

    def _phase(self, t):
        tau = np.asarray(t, dtype=float) - self.t0
        n = np.floor((tau + 0.5 * self.r) / self.hp)  # index of the segment, ramps centred
        u = tau - n * self.hp  # time since the centre of the last switch (in [-r/2, hp - r/2))
        return tau, n, u

    def value(self, t):
        tau, n, u = self._phase(t)
        sign = np.where(n % 2 == 0, 1.0, -1.0)
        v = sign * self.a
        if self.r > 0:
            ramp = (np.abs(u) < 0.5 * self.r) & (n >= 1)
            v = np.where(ramp, sign * self.a * (2 * u / self.r), v)
        return np.where(tau < 0, 0.0, v)

    def rate(self, t):
        tau, n, u = self._phase(t)
        if self.r == 0:
            return np.zeros_like(tau)
        sign = np.where(n % 2 == 0, 1.0, -1.0)
        ramp = (np.abs(u) < 0.5 * self.r) & (n >= 1) & (tau >= 0)
        return np.where(ramp, sign * 2 * self.a / self.r, 0.0)


def make_signal(spec, scale: float = 1.0) -> Signal:
    """A :class:`Signal` from a scenario signal section.

    Parameters
    ----------
    spec : object or None
        The section (``kind`` and its keys, module docstring); None: no signal.
    scale : float
        Multiplies the values (amplitude, offset, value), e.g. π/180 from the scenario's
        degrees to radians [signal unit per scenario unit].

    Returns
    -------
    Signal
    """
    if spec is None:
        return Zero()
    k = spec.kind
    if k == "none":
        return Zero()
    if k == "constant":
        return Constant(spec.value * scale)
    if k == "sine":
        return Sine(spec.amplitude * scale, spec.freq_hz, math.radians(spec.phase_deg), spec.offset * scale)
    if k == "chirp":
        return Chirp(spec.amplitude * scale, spec.f0_hz, spec.f1_hz, spec.duration_s, spec.start_s, spec.sweep,
                     spec.offset * scale)
    if k == "toggle":
        return Toggle(spec.amplitude * scale, spec.half_period_s, spec.ramp_s, spec.start_s)
    raise ValueError(f"kind = {k!r}: allowed 'none', 'constant', 'sine', 'chirp', 'toggle'")


class RotorInputs:
    """All inputs of the flap equation.

    Parameters
    ----------
    collective, lateral_cyclic, longitudinal_cyclic : Signal
        θ0, θ1c, θ1s [rad] (θ1c multiplies cos ψ: with ψ = 0 aft it tilts the disc
        laterally, so it is the lateral cyclic).
    roll_rate, pitch_rate : Signal
        p (right wing down +), q (nose up +) [rad/s].
    hub_heave : Signal
        Vertical hub acceleration, up + [in/s²] (gravity is added by the sensors).
    """

    def __init__(self, collective: Signal, lateral_cyclic: Signal, longitudinal_cyclic: Signal,
                 roll_rate: Signal, pitch_rate: Signal, hub_heave: Signal):
        self.collective = collective
        self.lateral_cyclic = lateral_cyclic
        self.longitudinal_cyclic = longitudinal_cyclic
        self.roll_rate = roll_rate
        self.pitch_rate = pitch_rate
        self.hub_heave = hub_heave

    @classmethod
    def from_scenario(cls, inp) -> "RotorInputs":
        d = math.pi / 180.0
        return cls(make_signal(inp.collective, d), make_signal(inp.lateral_cyclic, d),
                   make_signal(inp.longitudinal_cyclic, d), make_signal(inp.roll_rate, d),
                   make_signal(inp.pitch_rate, d), make_signal(inp.hub_heave, 1.0))
