"""The ``latency-model frame-rate`` study: what host frame rate a simulation needs to carry the
estimator model faithfully, and what the interface costs in data rate.

**The loop.** The estimator model (the data system: rotor-locked samples, each sample's latency,
the observer's discrete filter, the estimate held until the next one) runs inside a host
simulation. The host runs its own frame clock at ``f_h``: at each frame instant ``t_j = j/f_h``
it reads the estimator's held output, computes the scenario's law (``control.law``: individual
blade, or tip-path plane on the multiblade estimate: by default the one the estimator forms at
each estimate, as its host does; ``tpp_transform = "host"``, the host's own transform of the
blades' held estimates at its frame), and holds the command from ``t_j + control.compute_s``
until the next frame. That is the discrete-event model's ``control.update = "frame"`` (for the
tip-path-plane law, with the host's own transform). The reference
(**"the discrete-event loop"**) is the law run on each new estimate (``update = "estimate"``,
the loop of ``latency-model loop``): the host's frame clock is what this study adds.

**Stable-gain limit, exact.** :class:`HostFrameLoop` is the loop as a periodic linear system:
servo and flap integrated exactly (matrix exponentials) between events, and at each event the
exact map: a sample (each blade's filter stepped on the exact ``Ω²β`` and ``β̈`` at the sample
instant, blade azimuths included for the multiblade plant), an estimate becoming available
(the estimator's held output, and the multiblade transform with the azimuth of
``control.tpp_azimuth``), a host frame (the law on the held output), a command (held). The
timeline is one rev of the open-loop run's own (its sample instants, latencies, filter
intervals and measured speed); host frames are placed over the smallest whole number of revs
that holds a whole number of frames (the frame period stretched by at most
:data:`MAX_FRAME_STRETCH` to make the loop exactly periodic). The loop is stable when the
monodromy matrix's spectral radius is below 1
(:func:`~latency_model.control.linear.sampled.sampled_data_gain_limit` bisects on it). With
the host frame left out the same machinery gives the reference, and for the individual law
it reproduces :class:`~latency_model.control.linear.sampled.SampledLoop` (tested).

**Phase margin.** A periodic sampled-data loop has no single frequency response; the phase
margin is read from the exact discrete-time loop at the host's frame period
(:func:`host_discrete_loop`): the servo and flap with the estimator's recommended continuous
equivalent (hold included, ``latency-model loop``'s ``recommended`` model, plus the law's
compute time) behind the host's zero-order hold and sampler, discretised exactly (the delay
split into whole frames and a fraction, Franklin & Powell's modified z-transform), ``L(e^{jωT})``
on ``0 < ω < π/T``. The reference is the same model in continuous time
(:func:`~latency_model.control.linear.margins`, as ``loop.json``'s ``with_data_system``). The
same discrete loop gives a second, equivalent-model gain limit (``g_max_equivalent``), which
checks the exact one. (With the host's own tip-path-plane transform the equivalent model is the
2×2 fit with the open-loop summary's full coupling: the transform's azimuth keeps turning while
an estimate is held.)

**Estimate error.** The estimate the law reads, from the open-loop run (its chirp), sampled and
held at each host frame, against the estimator's held estimate, on instants incommensurate with
both clocks (DESIGN.md §6.3), after the observer has settled: RMS [rad] and relative to the
estimate's RMS. The instrumented blade's flap estimate (individual law), or the tip-path-plane
tilt ``(β̂1c, β̂1s)``, the length of the difference (tip-path-plane law).

**Interface data rate.** The signals that cross the estimator model's interface (the FMU's:
:func:`interface_signals`), each an 8-byte IEEE 754 double, once per host frame: for one rotor
in one process, ``signals × 8 B × f_h``; for a distributed simulation that sends them over a
network, one UDP/IPv4 datagram each way per frame, plus its Ethernet framing on the wire
(:data:`DATAGRAM_OVERHEAD_BYTES`).

**Time-domain check.** At one rate (:func:`des_check`), the discrete-event closed loop with
``control.update = "frame"`` at that rate is bisected for its stability limit
(:func:`latency_model.studies.loop.des_limit`) and set against the exact prediction. The
discrete-event tip-path-plane law in frame mode transforms each blade's held estimate with the
azimuth of the host's frame: the check applies to a tip-path-plane study only with
``tpp_transform = "host"`` (or ``tpp_azimuth = "sample"``, where the two are the same loop;
:func:`check_applies`).

Left out (as in :mod:`latency_model.control.linear.sampled`): A/D skew, sensor quantisation and
noise, the servo's rate and position limits (the discrete-event check has them).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from latency_model.control.des.attach import actuator_spec
from latency_model.control.linear import build_loop, margins, stable_gain_limit
from latency_model.control.linear.sampled import sampled_data_gain_limit
from latency_model.drawing import draw
from latency_model.errors import ScenarioError
from latency_model.fileio import write_text
from latency_model.physics.accommodation import VALID
from latency_model.physics.complementary import GAIN_PRESETS, filter_matrices, settling_time_s
from latency_model.results import clean_json
from latency_model.results.run import run
from latency_model.scenario import resolve
from latency_model.studies.loop import (
    SAMPLED_AFTER_SETTLING,
    _law,
    _plant,
    data_systems,
    des_limit,
    multiblade_data_systems,
)

#: The rates the study runs by default [Hz]: a flight simulation's 50-200 Hz, and faster.
DEFAULT_RATES_HZ = (50.0, 100.0, 200.0, 400.0, 1000.0, 2000.0)
#: Adequate: the stable-gain limit within this fraction of the reference's [-] ...
GAIN_TOLERANCE = 0.05
#: ... and the phase margin at the design gain within this many degrees of it [deg].
PHASE_TOLERANCE_DEG = 2.0
#: Who forms the tip-path-plane law's multiblade estimate (:class:`HostFrameLoop`).
TRANSFORMS = ("estimator", "host")
#: Lowest and highest host rate accepted [Hz].
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 1.0e5
#: Bytes of one signal: an IEEE 754 double (FMI 2.0 fmi2Real) [B].
DOUBLE_BYTES = 8
#: Wire bytes around one UDP datagram on Ethernet [B]: UDP header 8 (RFC 768), IPv4 header 20
#: without options (RFC 791), Ethernet II header 14 and frame check sequence 4, preamble and
#: start-of-frame delimiter 8, inter-frame gap 12 (IEEE 802.3). Payloads here are below the
#: 18-byte minimum padding threshold only for tiny interfaces (padding is then counted too).
DATAGRAM_OVERHEAD_BYTES = 8 + 20 + 14 + 4 + 8 + 12
#: Smallest Ethernet payload [B] (IEEE 802.3: 46 bytes of IP packet).
MIN_ETHERNET_PAYLOAD_BYTES = 46
#: Host frames are placed over at most this many revs to make the loop periodic [-] ...
MAX_REVS = 64
#: ... stretching the frame period by at most this fraction [-].
MAX_FRAME_STRETCH = 1.0e-6
#: Relative width of the bracket of every gain limit [-].
LIMIT_RTOL = 1.0e-6
#: Grid step of the estimate-error evaluation [s]: 0.1 ms / √2, incommensurate with both clocks.
ERROR_GRID_S = 1.0e-4 / math.sqrt(2.0)


# --------------------------------------------------------------------------- the rates flag

def parse_rates(text: str, flag: str = "--rates") -> tuple:
    """The host frame rates of ``--rates`` (``"50,100,200"``) [Hz], increasing, each once.

    Parameters
    ----------
    text : str
        Comma-separated rates [Hz].
    flag : str
        The flag's name for the message.

    Returns
    -------
    tuple of float
        The rates [Hz], sorted.

    Raises
    ------
    ScenarioError
        Naming the flag and the value, when a rate is not a number from
        :data:`MIN_RATE_HZ` to :data:`MAX_RATE_HZ` Hz, is given twice, or none is given.

    Examples
    --------
    >>> parse_rates("400, 50,100")
    (50.0, 100.0, 400.0)
    """
    allowed = f"allowed: comma-separated frame rates from {MIN_RATE_HZ:g} to {MAX_RATE_HZ:g} Hz, e.g. 50,100,200"
    items = [t.strip() for t in str(text).split(",")]
    if not any(items):
        raise ScenarioError([f"{flag} = {text!r}: no rate given ({allowed})"])
    out = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise ScenarioError([f"{flag} = {text!r}: {t!r} is not a number ({allowed})"]) from None
        if not (math.isfinite(v) and MIN_RATE_HZ <= v <= MAX_RATE_HZ):
            raise ScenarioError([f"{flag} = {text!r}: {t!r} is out of range ({allowed})"])
        if v in out:
            raise ScenarioError([f"{flag} = {text!r}: {t!r} is given twice (give each rate once)"])
        out.append(v)
    return tuple(sorted(out))


# --------------------------------------------------------------------------- the timeline

@dataclass(frozen=True, kw_only=True)
class EstimatorTimeline:
    """One rev of the estimator's timeline (it repeats every rev), every blade sampled together.

    Parameters
    ----------
    sample_s : tuple of float
        The rev's sample instants from its first, ``0 = t_0 < … < t_{N−1}`` [s].
    period_s : float
        The rev [s] (the next rev's first sample).
    latency_s : tuple of float
        Each sample's trigger to its estimate's availability [s], below the interval to the next sample.
    filter_dt_s : tuple of float
        The interval the observer's filter steps at each sample [s].
    filter_omega_rad_s : float
        The rotor speed the observer measures [rad/s].
    psi0_rad : float
        Blade 1's azimuth at the rev's first sample [rad].
    start_s : float
        The rev's first sample in the run [s] (places the host's frames ``j / f_h``).
    """

    sample_s: tuple
    period_s: float
    latency_s: tuple
    filter_dt_s: tuple
    filter_omega_rad_s: float
    psi0_rad: float = 0.0
    start_s: float = 0.0

    def __post_init__(self):
        t = np.asarray(self.sample_s, dtype=float)
        gaps = np.diff(np.append(t, self.period_s))
        lat = np.asarray(self.latency_s, dtype=float)
        if t.size < 1 or t[0] != 0.0 or np.any(gaps <= 0):
            raise ValueError("sample_s must start at 0 and increase, and period_s must end after the last sample")
        if lat.size != t.size or len(self.filter_dt_s) != t.size:
            raise ValueError(f"latency_s and filter_dt_s need one value per sample ({t.size})")
        if np.any(lat < 0) or np.any(lat >= gaps):
            raise ValueError("each estimate must be available before the next sample (a latency over one sample "
                             "interval is not modelled)")

    @property
    def intervals_s(self) -> np.ndarray:
        """``t_{k+1} − t_k`` of each sample, the last one to the next rev's first [s]."""
        return np.diff(np.append(np.asarray(self.sample_s), self.period_s))


def timeline_from_run(scn, delay_result) -> EstimatorTimeline:
    """The first complete rev of valid estimates of an open-loop run, after
    :data:`~latency_model.studies.loop.SAMPLED_AFTER_SETTLING` observer settling times.

    Parameters
    ----------
    scn : latency_model.scenario.Scenario
    delay_result : latency_model.results.run.RunResult
        The open-loop physics run (its traces, frame table and model's rotor azimuth).

    Returns
    -------
    EstimatorTimeline
    """
    o = scn.observer
    k1, k2 = GAIN_PRESETS.get(o.gains, (o.k1_per_rev, o.k2_per_rev))
    omega = _plant(scn).omega_rad_s
    t0 = SAMPLED_AFTER_SETTLING * settling_time_s(k1, k2, omega)
    ft = delay_result.frame_table
    rev_of = dict(zip(np.asarray(ft["frame"]).tolist(), np.asarray(ft["rev"]).tolist()))
    k_of = dict(zip(np.asarray(ft["frame"]).tolist(), np.asarray(ft["k_in_rev"]).tolist()))
    tr = delay_result.traces
    tr = tr[tr["t_sample_s"].to_numpy() > t0]
    frames = tr["frame"].to_numpy().astype(int)
    revs = np.array([rev_of[int(f)] for f in frames])
    ok = tr["status"].to_numpy() == VALID
    for R in np.unique(revs)[:-1]:
        idx = np.flatnonzero(revs == R)
        nxt = np.flatnonzero(revs == R + 1)
        if not len(nxt) or k_of[int(frames[idx[0]])] != 0 or k_of[int(frames[nxt[0]])] != 0:
            continue
        rows = np.append(idx, nxt[0])
        if ok[rows].all() and (np.diff(rows) == 1).all():
            sel = tr.iloc[rows]
            break
    else:
        raise ValueError("the open-loop run has no complete rev of valid estimates after the observer settled")
    t = sel["t_sample_s"].to_numpy(dtype=float)
    te = sel["estimate_s"].to_numpy(dtype=float)
    n = len(t) - 1
    model = getattr(delay_result, "model", None)
    if model is None and scn.control.law == "tpp":
        raise ValueError("the open-loop run has no model (run it in this process): the tip-path-plane loop needs "
                         "the rotor's azimuth at the rev's first sample")
    psi0 = float(model.rotor_speed.psi(np.array([t[0]]))[0]) if model is not None else 0.0
    return EstimatorTimeline(sample_s=tuple(t[:n] - t[0]), period_s=float(t[n] - t[0]),
                             latency_s=tuple(te[:n] - t[:n]),
                             filter_dt_s=tuple(sel["dt_s"].to_numpy(dtype=float)[:n]),
                             filter_omega_rad_s=float(np.mean(sel["omega_meas_rad_s"].to_numpy(dtype=float)[:n])),
                             psi0_rad=psi0, start_s=float(t[0]))


def host_period(rate_hz: float, rev_s: float) -> tuple[int, int]:
    """The loop's period with a host frame clock: ``(revs, frames)`` with ``frames`` host frames
    in ``revs`` revs, the fewest revs (up to :data:`MAX_REVS`) whose frame count is whole to
    :data:`MAX_FRAME_STRETCH`; otherwise the closest.

    Parameters
    ----------
    rate_hz : float
        Host frame rate f_h [Hz].
    rev_s : float
        The rev [s].

    Returns
    -------
    (int, int)
        Revs and frames in one period [-].

    Examples
    --------
    >>> host_period(100.0, 0.2), host_period(333.0, 0.2)
    ((1, 20), (5, 333))
    """
    best = None
    for q in range(1, MAX_REVS + 1):
        x = q * rate_hz * rev_s
        m = max(int(round(x)), 1)
        err = abs(m - x) / x
        if err <= MAX_FRAME_STRETCH:
            return q, m
        if best is None or err < best[0]:
            best = (err, q, m)
    return best[1], best[2]


# --------------------------------------------------------------------------- the exact periodic loop

class HostFrameLoop:
    """The closed loop with the estimator's real sampling, filter and hold, and the host's frame
    clock (or the law on each estimate): a periodic linear system (module docstring).

    Parameters
    ----------
    plant : LinearPlant
        :func:`~latency_model.control.linear.blade_flap_plant` (individual law) or
        :func:`~latency_model.control.linear.multiblade_flap_plant` (tip-path-plane law, no inflow).
    law : IndividualBladeLaw or TppLaw
    actuator : ActuatorSpec
        A servo of order 1 or 2 (``β̈`` must not depend on the command directly).
    timeline : EstimatorTimeline
    k1_per_rev, k2_per_rev : float
        The observer's gains ``K1 = k1 Ω``, ``K2 = k2 Ω`` [-].
    discretization : {"tustin", "zoh"}
    compute_s : float
        The law's compute time, frame (or estimate) to command [s].
    frame_rate_hz : float or None
        Host frame rate [Hz]; None: the law runs on each estimate (the reference).
    n_blades : int
        Blades of the multiblade plant (every one instrumented) [-]; 1 for the individual law.
    azimuth : {"use", "sample"}
        The multiblade transform's azimuth: when the transform is made, or at the estimate's
        sample (``control.tpp_azimuth``).
    transform : {"estimator", "host"}
        Tip-path-plane law: who forms the multiblade estimate. ``"estimator"``: the estimator
        model, at each estimate (its multiblade output, which the host samples); ``"host"``: the
        host, at each of its frames, from each blade's held estimate (the discrete-event model's
        ``control.update = "frame"``). They differ only with ``azimuth = "use"`` and a frame clock.
    """

    def __init__(self, *, plant, law, actuator, timeline: EstimatorTimeline, k1_per_rev: float,
                 k2_per_rev: float, discretization: str, compute_s: float, frame_rate_hz: float | None = None,
                 n_blades: int = 1, azimuth: str = "use", transform: str = "estimator"):
        from scipy.linalg import expm

        if transform not in TRANSFORMS:
            raise ValueError(f"transform={transform!r}: must be one of {', '.join(map(repr, TRANSFORMS))}")

        lp = build_loop(plant=plant, law=law, actuator=actuator)
        A, B = lp.A, lp.B
        n, m = A.shape[0], B.shape[1]
        na = lp.n_actuator_states
        om = plant.omega_rad_s
        tpp = plant.frame == "multiblade"
        nb = int(n_blades) if tpp else 1
        if np.any(np.abs(B[na:na + plant.n_flap_states]) > 0):
            raise ValueError("the flap acceleration depends on the command directly (ideal servo): give the loop a servo")
        K = np.asarray(law.matrix, dtype=float)
        ne = K.shape[1]  # the law's vector: [β, β̇/Ω] or [β1c, β1s, β̇1c/Ω, β̇1s/Ω]
        host_mb = tpp and transform == "host" and azimuth == "use" and frame_rate_hz is not None
        # state: x (n) | per blade y (2), last filter input (2) | held output E (ne; each blade's y with the
        # host's transform) | pending p (m) | command u (m)
        iy = [slice(n + 4 * b, n + 4 * b + 2) for b in range(nb)]
        iu = [slice(n + 4 * b + 2, n + 4 * b + 4) for b in range(nb)]
        iE = slice(n + 4 * nb, n + 4 * nb + (2 * nb if host_mb else ne))
        ip = slice(iE.stop, iE.stop + m)
        ic = slice(ip.stop, ip.stop + m)
        N = ic.stop
        self.n, self.N, self.m = n, N, m
        self._iE, self._ip, self._ic, self._K = iE, ip, ic, K
        omf = timeline.filter_omega_rad_s

        def meas(psi):
            """Rows of (Ω²β_i, β̈_i) of blade i at blade azimuth psi over x."""
            C = np.zeros((2, n))
            if not tpp:
                C[0, na] = om * om
                C[1] = A[na + 1]
                return C
            c, s = math.cos(psi), math.sin(psi)
            C[0, na], C[0, na + 1] = om * om * c, om * om * s
            C[1] = c * A[na + 2] + s * A[na + 3]
            C[1, na + 2] += -2 * om * s
            C[1, na + 3] += 2 * om * c
            C[1, na] += -om * om * c
            C[1, na + 1] += -om * om * s
            return C

        def output(psi, cols):
            """The law's vector from the blades' filter values at columns ``cols[b]``, ``cols[b] + 1``: ne × N."""
            T = np.zeros((ne, N))
            if not tpp:
                T[0, cols[0]] = T[1, cols[0] + 1] = 1.0 / (omf * omf)
                return T
            k = 2.0 / nb
            for b in range(nb):
                p = psi + 2 * math.pi * b / nb
                c, s = math.cos(p), math.sin(p)
                j1, j2 = cols[b], cols[b] + 1
                # β̂_b = y1/Ωf², β̂̇_b = y2/Ωf; multiblade_state with the law's Ω = om
                T[0, j1] += k * c / omf ** 2
                T[1, j1] += k * s / omf ** 2
                T[2, j2] += k * c / (omf * om)
                T[2, j1] += -k * s / omf ** 2
                T[3, j2] += k * s / (omf * om)
                T[3, j1] += k * c / omf ** 2
            return T

        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = A
        aug[:n, n:] = B
        cache = {}

        def flow(dt):
            key = round(dt, 15)
            if key not in cache:
                e = expm(aug * dt)
                F = np.eye(N)
                F[:n, :n] = e[:n, :n]
                F[:n, ic] = e[:n, n:]
                cache[key] = F
            return cache[key]

        tustin = discretization == "tustin"
        P = timeline.period_s
        t = np.asarray(timeline.sample_s)
        lat = np.asarray(timeline.latency_s)
        if frame_rate_hz is None:
            revs, frames, Th = 1, 0, None
        else:
            revs, frames = host_period(frame_rate_hz, P)
            Th = revs * P / frames
            if compute_s >= Th:
                raise ValueError(f"control.compute_s = {compute_s:g} s is not below the host frame period "
                                 f"{Th:g} s ({frame_rate_hz:g} Hz)")
        self.revs, self.frames = revs, frames
        self.frame_period_s = Th
        # events: (time, order, kind, data); ties: sample, estimate, frame, command
        ev = []
        for r in range(revs):
            for k in range(t.size):
                tk = r * P + t[k]
                ev.append((tk, 0, "sample", (k, timeline.psi0_rad + om * tk)))
                ta = tk + lat[k]
                psi_t = timeline.psi0_rad + om * (ta if azimuth == "use" else tk)
                ev.append((ta, 1, "estimate", psi_t))
                if Th is None:
                    ev.append((ta, 2, "frame", None))
                    ev.append(((ta + compute_s) % (revs * P), 3, "command", None))
        if Th is not None:
            phase = (-timeline.start_s) % Th  # the host's frames j / f_h of the run, from the rev's first sample
            for j in range(frames):
                tj = phase + j * Th
                ev.append((tj, 2, "frame", timeline.psi0_rad + om * tj))
                ev.append(((tj + compute_s) % (revs * P), 3, "command", None))
        ev.sort(key=lambda e: (e[0], e[1]))
        # gain-independent products between frame events: M = S_last · F(g) · ... · F(g) · S_0
        cols_y = [sl.start for sl in iy]
        cols_e = [iE.start + 2 * b for b in range(nb)]
        W = np.zeros((ne, N))
        W[:, iE] = np.eye(ne) if not host_mb else 0.0
        segs, reads, cur, t_now = [], [], np.eye(N), 0.0
        for te, _, kind, data in ev:
            cur = flow(te - t_now) @ cur
            t_now = te
            if kind == "frame":
                segs.append(cur)
                reads.append(K @ (output(data, cols_e) if host_mb else W))
                cur = np.eye(N)
                continue
            S = np.eye(N)
            if kind == "sample":
                k, psi = data
                dtf = timeline.filter_dt_s[k]
                Pf, Gf = (np.asarray(x) for x in filter_matrices(k1_per_rev * omf, k2_per_rev * omf, omf, dtf,
                                                                 discretization))
                for b in range(nb):
                    Cu = meas(psi + 2 * math.pi * b / nb)
                    S[iy[b], iy[b]] = Pf
                    S[iy[b], iu[b]] = Gf
                    if tustin:
                        S[iy[b], :n] = Gf @ Cu
                    S[iu[b], iu[b]] = 0.0
                    S[iu[b], :n] = Cu
            elif kind == "estimate":
                if host_mb:
                    S[iE, :] = 0.0
                    for b in range(nb):
                        S[cols_e[b]:cols_e[b] + 2, iy[b]] = np.eye(2)
                else:
                    S[iE, :] = output(data, cols_y)
            else:  # command
                S[ic, :] = 0.0
                S[ic, ip] = np.eye(m)
            cur = S @ cur
        cur = flow(revs * P - t_now) @ cur
        self._segments = segs
        self._reads = reads
        self._tail = cur

    def monodromy(self, gain: float) -> np.ndarray:
        """The map of the state at the period's start to the same instant a period later.

        Parameters
        ----------
        gain : float
            Loop gain g [-]: at each host frame the pending command is ``−g K`` times the law's vector.

        Returns
        -------
        numpy.ndarray
            N × N [-].
        """
        F = np.eye(self.N)
        F[self._ip, :] = 0.0
        M = np.eye(self.N)
        for S, R in zip(self._segments, self._reads):
            F[self._ip, :] = -float(gain) * R
            M = F @ (S @ M)
        return self._tail @ M

    def spectral_radius(self, gain: float) -> float:
        """Largest modulus of the monodromy matrix's eigenvalues at ``gain`` [-] (below 1: stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.monodromy(gain)))))


# --------------------------------------------------------------------------- the exact discrete host loop

@dataclass(frozen=True, kw_only=True)
class DiscreteHostLoop:
    """The host's loop in discrete time at its frame period (:func:`host_discrete_loop`).

    Attributes
    ----------
    Phi, Gamma0, Gamma1, C : numpy.ndarray
        ``x_{k+1} = Φ x_k + Γ0 u_{k−l} + Γ1 u_{k−l−1}``, law output ``v_k = C x_k`` [rad].
    lag_frames : int
        l, the whole frames of the delay [-].
    period_s : float
        The frame period T [s].
    """

    Phi: np.ndarray
    Gamma0: np.ndarray
    Gamma1: np.ndarray
    C: np.ndarray
    lag_frames: int
    period_s: float

    def closed_loop(self, gain: float) -> np.ndarray:
        """The closed loop's matrix, states ``[x_k, u_{k−1}, …, u_{k−l−1}]``, at ``gain`` [-]."""
        n, m = self.Phi.shape[0], self.C.shape[0]
        l = self.lag_frames
        N = n + m * (l + 1)
        M = np.zeros((N, N))
        u_now = -float(gain) * self.C  # u_k over x_k
        M[:n, :n] = self.Phi
        d = [slice(n + m * i, n + m * (i + 1)) for i in range(l + 1)]  # d[i] = u_{k-1-i}
        if l == 0:
            M[:n, :n] += self.Gamma0 @ u_now
        else:
            M[:n, d[l - 1]] += self.Gamma0
        M[:n, d[l]] += self.Gamma1
        M[d[0], :n] = u_now
        for i in range(1, l + 1):
            M[d[i], d[i - 1]] = np.eye(m)
        return M

    def spectral_radius(self, gain: float) -> float:
        """Largest closed-loop eigenvalue modulus at ``gain`` [-] (below 1: stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop(gain)))))

    def loop_response(self, w_rad_s) -> np.ndarray:
        """``L(e^{jωT})``, the loop broken at the host's command (g = 1), shape (n_w, m, m)."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        z = np.exp(1j * w * self.period_s)
        n = self.Phi.shape[0]
        l = self.lag_frames
        M = z[:, None, None] * np.eye(n) - self.Phi
        rhs = (self.Gamma0[None] * z[:, None, None] ** (-l) + self.Gamma1[None] * z[:, None, None] ** (-l - 1))
        return self.C @ np.linalg.solve(M, rhs)


def host_discrete_loop(lp, frame_rate_hz: float) -> DiscreteHostLoop:
    """The continuous loop ``lp`` (servo, flap, data-system model, delay τ) behind the host's
    zero-order hold and sampler at ``frame_rate_hz``, discretised exactly.

    The delay τ (the data system's and the law's compute time) commutes with the linear loop, so
    it acts on the held command: with ``τ = l T + τ'``, ``0 ≤ τ' < T``,
    ``Γ0 = ∫₀^{T−τ'} e^{As} ds B`` and ``Γ1 = e^{A(T−τ')} ∫₀^{τ'} e^{As} ds B``
    (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, §4.3.4).

    Parameters
    ----------
    lp : latency_model.control.linear.Loop
        :func:`~latency_model.control.linear.build_loop` with the data-system model.
    frame_rate_hz : float
        Host frame rate [Hz].

    Returns
    -------
    DiscreteHostLoop
    """
    from scipy.linalg import expm

    T = 1.0 / float(frame_rate_hz)
    A, B = lp.A, lp.B
    n, m = A.shape[0], B.shape[1]
    l = int(math.floor(lp.tau_s / T))
    frac = lp.tau_s - l * T
    if frac >= T * (1 - 1e-12):
        l, frac = l + 1, 0.0

    def integ(h):
        """(e^{Ah}, ∫₀^h e^{As} ds B)."""
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = A
        aug[:n, n:] = B
        e = expm(aug * h)
        return e[:n, :n], e[:n, n:]

    Phi, _ = integ(T)
    E2, G0 = integ(T - frac)
    _, G1 = integ(frac)
    return DiscreteHostLoop(Phi=Phi, Gamma0=G0, Gamma1=E2 @ G1, C=lp.C, lag_frames=l, period_s=T)


def discrete_phase_margin(dl: DiscreteHostLoop, gain: float, *, n_grid: int = 20000) -> tuple:
    """Phase margin of the discrete host loop at ``gain``: at each gain crossover of a
    characteristic locus of ``g L(e^{jωT})`` on ``0 < ω < π/T``, ``(180° + ∠) mod 360°``, the
    smallest; for a loop unstable at ``gain``, ``180° + ∠`` wrapped to (−180°, 180°], smallest in
    magnitude (both as :func:`~latency_model.control.linear.margins`).

    Parameters
    ----------
    dl : DiscreteHostLoop
    gain : float
        Loop gain g [-].
    n_grid : int
        Grid points (logarithmic) before the crossings are refined [-].

    Returns
    -------
    (float, float or None)
        Phase margin [deg] (inf without a crossover) and the crossover frequency [Hz].
    """
    from scipy.optimize import brentq

    T = dl.period_s
    w_ny = math.pi / T
    w = np.logspace(math.log10(w_ny) - 6, math.log10(w_ny * (1 - 1e-9)), n_grid)

    def lam(om):
        return np.linalg.eigvals(gain * dl.loop_response([om])[0])

    mags = np.sort(np.abs(np.linalg.eigvals(gain * dl.loop_response(w))), axis=1)  # (n_w, m)
    stable = dl.spectral_radius(gain) < 1.0
    best = (math.inf, None)
    for j in range(mags.shape[1]):
        f = mags[:, j] - 1.0
        for k in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0):
            def g(om, j=j):
                return float(np.sort(np.abs(lam(om)))[j] - 1.0)
            om = brentq(g, w[k], w[k + 1], xtol=1e-12 * w[k + 1])
            lv = lam(om)
            v = lv[np.argmin(np.abs(np.abs(lv) - 1.0))]
            pm = (180.0 + math.degrees(np.angle(v))) % 360.0
            if not stable:
                pm = pm - 360.0 if pm > 180.0 else pm
            if abs(pm) < abs(best[0]):
                best = (pm, om / (2 * math.pi))
    return best


# --------------------------------------------------------------------------- estimate error, data rate

def held(t_avail_s, values, t_s) -> np.ndarray:
    """A held signal: at each ``t_s`` the last value (row of ``values``) whose ``t_avail_s <= t``
    (NaN before the first) [the values' unit]."""
    ta = np.asarray(t_avail_s, dtype=float)
    v = np.asarray(values, dtype=float)
    i = np.searchsorted(ta, np.asarray(t_s, dtype=float), side="right") - 1
    before = (i < 0).reshape(i.shape + (1,) * (v.ndim - 1))
    return np.where(before, np.nan, v[np.clip(i, 0, None)])


def estimate_error(t_avail_s, values, *, frame_rate_hz: float, t0_s: float, t1_s: float,
                   host_reading=None) -> tuple[float, float]:
    """RMS of the host's sampled-and-held estimate minus the estimator's held estimate.

    Parameters
    ----------
    t_avail_s, values : array_like
        The estimator's estimates: availability [s] and value [rad] (a row per estimate for a
        vector, e.g. the tip-path-plane tilt), in time order.
    frame_rate_hz : float
        Host frame rate; its frames at ``j / f_h`` [Hz].
    t0_s, t1_s : float
        The window [s].
    host_reading : callable or None
        ``host_reading(t_frame_s)``: what the host reads at its frame instants [rad]; None: the
        estimator's held value there.

    Returns
    -------
    (float, float)
        RMS error (of the vector difference's length) [rad] and the estimate's own RMS over the
        window [rad].

    Examples
    --------
    A ramp estimate of slope 1 rad/s at 1 kHz, read by a host at 100 Hz: the host's value lags
    the estimator's by 0, 1, …, 9 ms, each equally often, RMS √28.5 ms:

    >>> ta = np.arange(0.0, 2.0, 1e-3)
    >>> e, _ = estimate_error(ta, ta, frame_rate_hz=100.0, t0_s=0.5, t1_s=1.5)
    >>> round(e * 1e3, 2)
    5.34
    """
    t = np.arange(t0_s + 0.5 * ERROR_GRID_S, t1_s, ERROR_GRID_S)
    e = held(t_avail_s, values, t)
    Th = 1.0 / frame_rate_hz
    th = np.floor(t / Th) * Th
    h = held(t_avail_s, values, th) if host_reading is None else np.asarray(host_reading(th), dtype=float)
    e, h = e.reshape(t.size, -1), h.reshape(t.size, -1)
    ok = np.isfinite(e).all(axis=1) & np.isfinite(h).all(axis=1)
    d = h[ok] - e[ok]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))), float(np.sqrt(np.mean(np.sum(e[ok] ** 2, axis=1))))


def tilt(beta_rad, psi_rad) -> np.ndarray:
    """The tip-path-plane tilt ``(β1c, β1s)`` of N blade values per row [rad] at blade 1's azimuth
    ``psi_rad`` per row [rad] (blade i at ``ψ + 2π(i−1)/N``): shape (rows, 2).

    Examples
    --------
    >>> psi = np.array([0.3])
    >>> b = 0.02 * np.cos(psi[:, None] + 2 * np.pi * np.arange(4) / 4 - 0.5)   # a tilt of 0.02 rad at 0.5 rad
    >>> np.round(tilt(b, psi), 6)
    array([[0.017552, 0.009589]])
    """
    b = np.atleast_2d(np.asarray(beta_rad, dtype=float))
    nb = b.shape[1]
    p = np.asarray(psi_rad, dtype=float).reshape(-1, 1) + 2 * np.pi * np.arange(nb) / nb
    return 2.0 / nb * np.column_stack([np.sum(b * np.cos(p), axis=1), np.sum(b * np.sin(p), axis=1)])


def interface_signals(*, n_blades: int, instrumented: tuple) -> tuple[tuple, tuple]:
    """The signals across the estimator model's interface (the FMU's), each a double.

    Inputs: each instrumented blade's true flap angle and rate, the rotor azimuth and speed.
    Outputs: each instrumented blade's estimated flap angle and rate; with every blade
    instrumented (N ≥ 3), the multiblade ``β0, β1c, β1s`` (and ``βd`` for even N) as the
    estimator's host forms them; a status.

    Parameters
    ----------
    n_blades : int
        Blades of the rotor [-].
    instrumented : tuple of int
        The instrumented blades, 1-based.

    Returns
    -------
    (tuple of str, tuple of str)
        Input and output signal names.

    Examples
    --------
    >>> i, o = interface_signals(n_blades=3, instrumented=(1,))
    >>> len(i), len(o), o
    (4, 3, ('beta_hat_1', 'beta_dot_hat_1', 'status'))
    """
    ins, outs = [], []
    for b in instrumented:
        ins += [f"beta_{b}", f"beta_dot_{b}"]
        outs += [f"beta_hat_{b}", f"beta_dot_hat_{b}"]
    ins += ["psi", "omega"]
    if len(instrumented) == n_blades and n_blades >= 3:
        outs += ["beta_0_hat", "beta_1c_hat", "beta_1s_hat"] + (["beta_d_hat"] if n_blades % 2 == 0 else [])
    outs.append("status")
    return tuple(ins), tuple(outs)


def data_rate(*, n_inputs: int, n_outputs: int, rate_hz: float) -> dict:
    """The interface's data rate at one host frame rate.

    Parameters
    ----------
    n_inputs, n_outputs : int
        Doubles into and out of the estimator model per frame [-].
    rate_hz : float
        Host frame rate [Hz].

    Returns
    -------
    dict
        ``bytes_per_frame`` [B] (both directions' payload), ``one_rotor_bit_s`` (payload × 8 × rate)
        [bit/s], ``network_bytes_per_frame`` [B] (one datagram each way with
        :data:`DATAGRAM_OVERHEAD_BYTES`, payload padded to the Ethernet minimum) and
        ``network_bit_s`` [bit/s].

    Examples
    --------
    >>> d = data_rate(n_inputs=4, n_outputs=3, rate_hz=1000.0)
    >>> d["bytes_per_frame"], d["one_rotor_bit_s"], d["network_bytes_per_frame"], d["network_bit_s"]
    (56, 448000.0, 188, 1504000.0)
    """
    def wire(k):
        ip_bytes = 20 + 8 + DOUBLE_BYTES * k
        return DATAGRAM_OVERHEAD_BYTES - 28 + max(ip_bytes, MIN_ETHERNET_PAYLOAD_BYTES)

    payload = DOUBLE_BYTES * (n_inputs + n_outputs)
    net = wire(n_inputs) + wire(n_outputs)
    return {"bytes_per_frame": payload, "one_rotor_bit_s": 8.0 * payload * rate_hz,
            "network_bytes_per_frame": net, "network_bit_s": 8.0 * net * rate_hz}


# --------------------------------------------------------------------------- results

@dataclass(frozen=True, kw_only=True)
class FrameRatePoint:
    """One host frame rate's figures.

    Attributes
    ----------
    rate_hz : float
        Host frame rate [Hz].
    g_max : float
        Exact stable-gain limit with the host's frame clock [-].
    g_max_error : float
        ``g_max / g_max(reference) − 1`` [-].
    g_max_equivalent : float
        The discrete host loop's limit with the equivalent data-system model [-] (a check).
    phase_margin_deg : float or None
        At the design gain, the discrete host loop [deg].
    phase_margin_change_deg : float or None
        Less the reference's [deg].
    gain_crossover_hz : float or None
        Where it is read [Hz].
    estimate_rms_error_rad : float
        The host's held estimate against the estimator's [rad]: the instrumented blade's flap
        estimate (individual law), the tip-path-plane tilt's (tip-path-plane law).
    estimate_rms_error_fraction : float
        The same over the estimate's RMS [-].
    bytes_per_frame, network_bytes_per_frame : int
        Interface payload, and on the wire with one datagram each way [B].
    one_rotor_bit_s, network_bit_s : float
        Their data rates [bit/s].
    stable_at_design_gain : bool
        The exact loop is stable at the design gain (else the phase margin is that of an unstable
        loop: past the limit).
    adequate : bool
        Stable at the design gain, and within both tolerances.
    revs, frames : int
        The exact loop's period: frames in revs [-].
    """

    rate_hz: float
    g_max: float
    g_max_error: float
    g_max_equivalent: float
    phase_margin_deg: float | None
    phase_margin_change_deg: float | None
    gain_crossover_hz: float | None
    estimate_rms_error_rad: float
    estimate_rms_error_fraction: float
    bytes_per_frame: int
    one_rotor_bit_s: float
    network_bytes_per_frame: int
    network_bit_s: float
    stable_at_design_gain: bool
    adequate: bool
    revs: int
    frames: int

    def as_dict(self) -> dict:
        """The point as a flat mapping (the CSV's row)."""
        return {k: getattr(self, k) for k in CSV_COLUMNS}


#: The columns of ``frame_rate.csv``, in order.
CSV_COLUMNS = ("rate_hz", "g_max", "g_max_error", "g_max_equivalent", "phase_margin_deg", "phase_margin_change_deg",
               "gain_crossover_hz", "estimate_rms_error_rad", "estimate_rms_error_fraction", "bytes_per_frame",
               "one_rotor_bit_s", "network_bytes_per_frame", "network_bit_s", "stable_at_design_gain", "adequate", "revs",
               "frames")


@dataclass(frozen=True, kw_only=True)
class FrameRateStudy:
    """What ``frame_rate.json`` holds (:func:`frame_rate_study`).

    Attributes
    ----------
    scenario : str
        The scenario's name.
    law : str
        ``control.law``.
    design_gain : float
        ``control.gain`` [-].
    reference : dict
        The law on each estimate: ``g_max`` (exact) [-], ``g_max_continuous`` (equivalent model) [-],
        ``phase_margin_deg`` [deg], ``sample_rate_hz`` (the estimator's mean) [Hz], ``latency_s`` (mean) [s].
    points : tuple of FrameRatePoint
        One per rate, increasing.
    gain_tolerance : float
        [-].
    phase_tolerance_deg : float
        [deg].
    lowest_adequate_hz : float or None
        The lowest rate that, with every higher rate of the study, keeps both tolerances [Hz].
    interface : dict
        ``inputs``, ``outputs`` (signal names) and ``assumptions``.
    check : dict or None
        The time-domain check (:func:`des_check`).
    """

    scenario: str
    law: str
    design_gain: float
    reference: dict
    points: tuple
    gain_tolerance: float
    phase_tolerance_deg: float
    lowest_adequate_hz: float | None
    interface: dict
    check: dict | None = None
    #: Details of the method (JSON ``details``).
    details: dict = field(default_factory=dict)

    def with_check(self, check: dict | None) -> "FrameRateStudy":
        """The same study with the time-domain check's figures."""
        return FrameRateStudy(**{**{k: getattr(self, k) for k in self.__dataclass_fields__}, "check": check})

    def point(self, rate_hz: float) -> FrameRatePoint:
        """The point at ``rate_hz`` [Hz]."""
        for p in self.points:
            if p.rate_hz == rate_hz:
                return p
        raise KeyError(f"rate_hz={rate_hz!r}: the study's rates are {[p.rate_hz for p in self.points]}")

    def answer(self) -> str:
        """The paper's question for this rig, in one paragraph."""
        ref = self.reference
        if self.lowest_adequate_hz is None:
            head = (f"No rate of the study keeps the stable-gain limit within {100 * self.gain_tolerance:g} % and "
                    f"the phase margin within {self.phase_tolerance_deg:g} deg of the law run on each estimate")
            return head + f"; try rates above {self.points[-1].rate_hz:g} Hz."
        p = self.point(self.lowest_adequate_hz)
        return (f"A host simulation needs a frame rate of at least {p.rate_hz:g} Hz "
                f"({p.rate_hz / ref['sample_rate_hz']:.3g} x the estimator's {ref['sample_rate_hz']:.4g} samples/s) "
                f"to keep the stable-gain limit within {100 * self.gain_tolerance:g} % "
                f"({100 * p.g_max_error:+.1f} %) and the phase margin at g = {self.design_gain:g} within "
                f"{self.phase_tolerance_deg:g} deg ({p.phase_margin_change_deg:+.2f} deg) of the law run on each "
                f"estimate; its interface then carries {p.one_rotor_bit_s / 1e3:.4g} kbit/s for one rotor, "
                f"{p.network_bit_s / 1e3:.4g} kbit/s over a network (one UDP datagram each way per frame).")

    def as_json(self) -> dict:
        """The JSON document of ``frame_rate.json``."""
        return clean_json({
            "scenario": self.scenario, "law": self.law, "design_gain": self.design_gain,
            "reference": self.reference,
            "tolerances": {"gain_fraction": self.gain_tolerance, "phase_margin_deg": self.phase_tolerance_deg},
            "lowest_adequate_hz": self.lowest_adequate_hz, "answer": self.answer(),
            "points": [p.as_dict() for p in self.points],
            "interface": self.interface, "check": self.check, "details": self.details})

    def csv_text(self) -> str:
        """``frame_rate.csv``: one row per rate (:data:`CSV_COLUMNS`)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        for p in self.points:
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in p.as_dict().values()])
        return buf.getvalue()

    def write(self, out_dir) -> list[Path]:
        """Write ``frame_rate.json`` and ``frame_rate.csv`` into ``out_dir``; returns the paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        return [write_text(out / "frame_rate.json", json.dumps(self.as_json(), indent=2) + "\n"),
                write_text(out / "frame_rate.csv", self.csv_text())]

    def plot(self):
        """The study's figure (:func:`latency_model.plots.frame_rate.frame_rate_figure`)."""
        return draw("frame_rate", self)

    def text(self) -> str:
        """The table, as the CLI prints it."""
        ref = self.reference
        lines = [f"{self.scenario}: law {self.law}, design gain g = {self.design_gain:g}",
                 f"reference (law on each estimate, {ref['sample_rate_hz']:.4g} samples/s): g_max "
                 f"{ref['g_max']:.4g} (exact), phase margin {_f(ref['phase_margin_deg'], '.2f')} deg",
                 f"{'rate Hz':>8} {'g_max':>8} {'vs ref':>8} {'g_max eq':>8} {'PM deg':>7} {'dPM deg':>8} "
                 f"{'RMS err deg':>11} {'kbit/s':>9} {'net kbit/s':>10}  ok"]
        for p in self.points:
            lines.append(f"{p.rate_hz:8g} {p.g_max:8.4g} {100 * p.g_max_error:+7.1f}% {p.g_max_equivalent:8.4g} "
                         f"{_f(p.phase_margin_deg, '7.2f')} {_f(p.phase_margin_change_deg, '+8.2f')} "
                         f"{math.degrees(p.estimate_rms_error_rad):11.4f} {p.one_rotor_bit_s / 1e3:9.4g} "
                         f"{p.network_bit_s / 1e3:10.4g}  {'yes' if p.adequate else 'no'}"
                         + ("" if p.stable_at_design_gain else " (unstable at the design gain)"))
        if self.check:
            c = self.check
            lines.append(f"time-domain check at {c['rate_hz']:g} Hz: discrete-event g_max {c['g_max_des']:.4g} vs "
                         f"exact {c['g_max_exact']:.4g} ({100 * c['error']:+.1f} %)")
        lines.append(self.answer())
        return "\n".join(lines)


def _f(v, fmt: str) -> str:
    return "n/a".rjust(len(format(0.0, fmt))) if v is None else format(v, fmt)


# --------------------------------------------------------------------------- the study

def _tilt_estimates(scn, delay_result, host_mb: bool):
    """The tip-path-plane tilt the estimator forms at each estimate (``control.tpp_azimuth``'s
    azimuth), and what the host reads at its frames (None: the same held; ``host_mb``: its own
    transform of the blades' held estimates with the frame's azimuth): ``(t_avail_s, tilt, reading)``."""

    model = delay_result.model
    if model is None or len(getattr(model, "observers", {})) != scn.rotor.blades:
        raise ValueError("the tip-path-plane estimate error needs the open-loop run's model with every blade's observer")
    recs = [model.observers[b].rec for b in sorted(model.observers)]
    n = min(r["frame"].size for r in recs)
    if any(not np.array_equal(r["frame"][:n], recs[0]["frame"][:n]) for r in recs):
        raise ValueError("the blades' observers did not update on the same frames")
    ok = np.all([r["status"][:n] == VALID for r in recs], axis=0)
    ta = recs[0]["estimate_s"][:n][ok]
    B = np.column_stack([r["beta_hat_rad"][:n][ok] for r in recs])
    if scn.control.tpp_azimuth == "sample":
        ts = dict(zip(delay_result.traces["frame"].tolist(), delay_result.traces["t_sample_s"].tolist()))
        t_psi = np.array([ts[int(f)] for f in recs[0]["frame"][:n][ok]])
    else:
        t_psi = ta
    psi = model.rotor_speed.psi

    def reading(th):
        return tilt(held(ta, B, th), psi(th))

    return ta, tilt(B, psi(t_psi)), (reading if host_mb else None)


def lowest_adequate(points) -> float | None:
    """The lowest rate whose point, and every point of a higher rate, is adequate [Hz] (None: the
    highest rate's is not).

    Parameters
    ----------
    points : sequence
        Objects with ``rate_hz`` [Hz] and ``adequate``, in any order.

    Returns
    -------
    float or None

    Examples
    --------
    >>> from types import SimpleNamespace as P
    >>> lowest_adequate([P(rate_hz=50, adequate=True), P(rate_hz=100, adequate=False), P(rate_hz=200, adequate=True)])
    200
    """
    lowest = None
    for p in sorted(points, key=lambda p: p.rate_hz, reverse=True):
        if not p.adequate:
            break
        lowest = p.rate_hz
    return lowest


def frame_rate_study(scn, *, rates_hz=DEFAULT_RATES_HZ, gain_tolerance: float = GAIN_TOLERANCE,
                     phase_tolerance_deg: float = PHASE_TOLERANCE_DEG, tpp_transform: str = "estimator",
                     delay_result=None) -> FrameRateStudy:
    """Run the study for scenario ``scn`` (its ``[control]`` law, the flap model on).

    Parameters
    ----------
    scn : latency_model.scenario.Scenario
    rates_hz : sequence of float
        Host frame rates [Hz].
    gain_tolerance : float
        Adequate: ``|g_max / g_max(ref) − 1|`` at most this [-].
    phase_tolerance_deg : float
        Adequate: ``|PM − PM(ref)|`` at most this [deg].
    tpp_transform : {"estimator", "host"}
        Tip-path-plane law: the multiblade estimate the host's law reads, the estimator's output
        (formed at each estimate) or the host's own transform of the blades' held estimates at each
        frame (:class:`HostFrameLoop`). The phase margin's equivalent model is the recommended one
        for the first, the 2×2 fit with the open-loop summary's full coupling for the second (its
        transform's azimuth keeps turning while an estimate is held).
    delay_result : RunResult or None
        The open-loop run (None: run it, ``control.enabled = false``).

    Returns
    -------
    FrameRateStudy
    """
    c, o = scn.control, scn.observer
    tpp = c.law == "tpp"
    if delay_result is None:
        delay_result = run(resolve(scn, {"control.enabled": False}))
    rep = delay_result.delay
    if rep is None:
        raise ValueError("the open-loop run has no delay report (needs the flap model and a chirp input)")
    plant = _plant(scn)
    om = plant.omega_rad_s
    law, act = _law(scn), actuator_spec(scn)
    k1, k2 = GAIN_PRESETS.get(o.gains, (o.k1_per_rev, o.k2_per_rev))
    tl = timeline_from_run(scn, delay_result)
    nb = scn.rotor.blades
    if tpp:
        ds = multiblade_data_systems(rep, delay_result.summary.multiblade, om, c.tpp_azimuth, after_s=c.compute_s)
    else:
        ds = data_systems(rep, om / (2 * math.pi), after_s=c.compute_s)
    lp = build_loop(plant=plant, law=law, data=ds["recommended"], actuator=act)
    # the host's own transform at its frames, unsynchronised to the estimates, turns the held blade
    # estimates with the azimuth of the frame: the open-loop fit's full coupling (multiblade_data_systems)
    host_mb = tpp and tpp_transform == "host" and c.tpp_azimuth == "use"
    lp_host = build_loop(plant=plant, law=law, data=ds["multiblade_fit"], actuator=act) if host_mb else lp

    def exact(rate):
        return HostFrameLoop(plant=plant, law=law, actuator=act, timeline=tl, k1_per_rev=k1, k2_per_rev=k2,
                             discretization=o.discretization, compute_s=c.compute_s, frame_rate_hz=rate,
                             n_blades=nb, azimuth=c.tpp_azimuth if tpp else "use", transform=tpp_transform)

    lim_cont = stable_gain_limit(lp)
    g_cont = lim_cont.g_max
    ref_loop = exact(None)
    g_ref = sampled_data_gain_limit(ref_loop, g_guess=g_cont, rtol=LIMIT_RTOL).g_max
    pm_ref = margins(lp, c.gain).phase_margin_deg
    pm_ref = pm_ref if math.isfinite(pm_ref) else None
    # the estimate error: the instrumented blade's held estimate (the tip-path-plane tilt for the tpp
    # law), after the observer settled
    tr = delay_result.traces
    okv = tr["status"].to_numpy() == VALID
    ta = tr["estimate_s"].to_numpy(dtype=float)[okv]
    bh = tr["beta_hat_rad"].to_numpy(dtype=float)[okv]
    reading, which = None, f"blade {o.blade}'s flap estimate"
    if tpp:
        ta, bh, reading = _tilt_estimates(scn, delay_result, host_mb)
        which = "the tip-path-plane tilt (beta_1c, beta_1s) the law reads, length of the difference"
    t0 = SAMPLED_AFTER_SETTLING * settling_time_s(k1, k2, om)
    t1 = float(ta[-1]) if ta.size else t0
    instrumented = tuple(sorted(getattr(delay_result.model, "observers", {}) or (o.blade,)))
    ins, outs = interface_signals(n_blades=nb, instrumented=instrumented)
    points, stretch = [], {}
    for rate in rates_hz:
        hl = exact(rate)
        g = sampled_data_gain_limit(hl, g_guess=g_ref, rtol=LIMIT_RTOL).g_max
        dl = host_discrete_loop(lp_host, rate)
        g_eq = sampled_data_gain_limit(dl, g_guess=g_cont, rtol=LIMIT_RTOL).g_max
        pm, fc = discrete_phase_margin(dl, c.gain)
        pm = pm if math.isfinite(pm) else None
        dpm = None if pm is None or pm_ref is None else pm - pm_ref
        err, rms = estimate_error(ta, bh, frame_rate_hz=rate, t0_s=t0, t1_s=t1, host_reading=reading)
        dr = data_rate(n_inputs=len(ins), n_outputs=len(outs), rate_hz=rate)
        stable = c.gain < g
        ok = stable and abs(g / g_ref - 1.0) <= gain_tolerance and dpm is not None and abs(dpm) <= phase_tolerance_deg
        stretch[f"{rate:g}"] = hl.frame_period_s * rate - 1.0
        points.append(FrameRatePoint(rate_hz=float(rate), g_max=g, g_max_error=g / g_ref - 1.0, g_max_equivalent=g_eq,
                                     phase_margin_deg=pm, phase_margin_change_deg=dpm, gain_crossover_hz=fc,
                                     estimate_rms_error_rad=err, estimate_rms_error_fraction=err / rms if rms else
                                     math.nan, stable_at_design_gain=bool(stable), adequate=bool(ok), revs=hl.revs, frames=hl.frames, **dr))
    lowest = lowest_adequate(points)
    lat = np.asarray(tl.latency_s)
    reference = {"g_max": g_ref, "g_max_continuous": g_cont, "limit_frequency_hz": lim_cont.frequency_hz,
                 "phase_margin_deg": pm_ref,
                 "sample_rate_hz": len(tl.sample_s) / tl.period_s, "latency_s": float(lat.mean()),
                 "compute_s": c.compute_s,
                 "data_system": {"kind": ds["recommended"].kind, "tau_s": ds["recommended"].tau_s,
                                 "K": ds["recommended"].K, "T_s": ds["recommended"].T_s,
                                 "coupling_deg": ds["recommended"].coupling_deg},
                 "note": "the law run on each new estimate (control.update = 'estimate'): the loop of "
                         "latency-model loop; g_max from the exact sampled-data model, the phase margin from the "
                         "recommended continuous equivalent (hold included) plus the law's compute time"}
    interface = {"inputs": list(ins), "outputs": list(outs), "bytes_per_signal": DOUBLE_BYTES,
                 "assumptions": [
                     "every signal an 8-byte IEEE 754 double (FMI 2.0 fmi2Real), exchanged once per host frame",
                     "inputs: each instrumented blade's true flap angle and rate, the rotor azimuth and speed; "
                     "outputs: each instrumented blade's estimated flap angle and rate, the multiblade estimate "
                     "(beta_0, beta_1c, beta_1s, and beta_d for an even count) when every blade is instrumented, "
                     "and a status",
                     "one rotor: payload only (signals x 8 B x rate), both directions together",
                     f"network: one UDP/IPv4 datagram each way per frame, {DATAGRAM_OVERHEAD_BYTES} B of UDP, IPv4, "
                     "Ethernet header, FCS, preamble and inter-frame gap around each, the IP packet padded to 46 B",
                 ]}
    details = {"timeline": {"samples_per_rev": len(tl.sample_s), "rev_s": tl.period_s,
                            "intervals_s": sorted({round(float(x), 12) for x in tl.intervals_s}),
                            "latency_min_s": float(lat.min()), "latency_max_s": float(lat.max()),
                            "rev_start_s": tl.start_s},
               "estimate_error_window_s": [t0, t1], "estimate_error_of": which,
               "frame_period_stretch": stretch,
               "tpp_transform": tpp_transform if tpp else None,
               "host_data_system": {"kind": lp_host.data.kind, "tau_s": lp_host.data.tau_s, "K": lp_host.data.K,
                                    "T_s": lp_host.data.T_s, "coupling_deg": lp_host.data.coupling_deg},
               "method": {"g_max": "monodromy of the periodic loop: servo and flap exact between events, the rev's "
                                   "sample instants and latencies, the observer's discrete filter, the estimator's "
                                   "held output, the host's frames and held command (ideal sensors, no A/D skew, "
                                   "no servo limits)",
                          "g_max_equivalent": "the discrete host loop (exact ZOH at the frame period) with the "
                                              "recommended continuous equivalent of the estimate",
                          "phase_margin": "the discrete host loop, L(exp(j w T)) for 0 < w < pi/T; reference: the "
                                          "continuous loop with the same model (exact delay)"}}
    return FrameRateStudy(scenario=scn.name, law=c.law, design_gain=c.gain, reference=reference,
                          points=tuple(points), gain_tolerance=gain_tolerance, phase_tolerance_deg=phase_tolerance_deg,
                          lowest_adequate_hz=lowest, interface=interface, details=details)


def check_applies(scn, study: FrameRateStudy) -> bool:
    """Whether the discrete-event frame mode is the loop ``study`` computed (:func:`des_check`).

    Parameters
    ----------
    scn : latency_model.scenario.Scenario
    study : FrameRateStudy

    Returns
    -------
    bool
    """
    c = scn.control
    return c.law != "tpp" or c.tpp_azimuth == "sample" or study.details.get("tpp_transform") == "host"


def des_check(scn, study: FrameRateStudy, rate_hz: float, *, rtol: float = 0.01) -> dict:
    """The time-domain check at ``rate_hz``: the discrete-event closed loop with
    ``control.update = "frame"`` at that rate, its stability limit bisected
    (:func:`latency_model.studies.loop.des_limit`), against the exact prediction.

    Parameters
    ----------
    scn : latency_model.scenario.Scenario
        Individual-blade law, or tip-path-plane with ``study`` made with ``tpp_transform = "host"``
        (what the discrete-event model's frame mode does) or ``control.tpp_azimuth = "sample"``.
    study : FrameRateStudy
        Holds the prediction at ``rate_hz``.
    rate_hz : float
        One of the study's rates [Hz].
    rtol : float
        Bisection bracket [-].

    Returns
    -------
    dict
        ``rate_hz``, ``g_max_des``, ``g_max_exact``, ``error`` (exact / des − 1) [-], ``runs``.
    """
    if not check_applies(scn, study):
        raise ValueError("the discrete-event tip-path-plane law in frame mode forms the multiblade estimate itself: "
                         "the time-domain check needs the study's tpp_transform = 'host' (or tpp_azimuth = 'sample')")
    p = study.point(rate_hz)
    s = resolve(scn, {"control.update": "frame", "control.frame_rate_hz": float(rate_hz)})
    g, runs = des_limit(s, p.g_max, rtol=rtol, burst_hz=study.reference["limit_frequency_hz"])
    return {"rate_hz": float(rate_hz), "g_max_des": g, "g_max_exact": p.g_max,
            "error": p.g_max / g - 1.0 if math.isfinite(g) else None,
            "runs": [r.as_dict() for r in runs],
            "method": "discrete-event closed loop, control.update = 'frame', free-decay pole of the blade mode "
                      "bisected on its real part (latency_model.studies.loop.des_limit)"}

