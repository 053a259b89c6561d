"""Figures of the closed loop: the blade mode against loop gain, discrete-event
points against each equivalent model.

Built as :class:`matplotlib.figure.Figure` objects (no pyplot); units on every axis. The ``loop``
command draws its two figures in a child process forked before the study
(:class:`LoopPngsBeside`): the same files as :func:`loop_pngs`.
"""

from __future__ import annotations

import json
import math
import os
import pickle
from pathlib import Path

import numpy as np

from latency_model.control.linear import Mode, closed_loop_response, root_locus
from latency_model.plots._figure import new_figure, png_setup, write_png
from latency_model.progress import silence
from latency_model.results.files import can_fork, flush_streams, write_in_parallel

#: Colours of the models, the same in every figure.
COLORS = {"ideal": "tab:green", "pure_delay": "tab:blue", "loes": "tab:cyan", "paper_1_64_rev": "tab:orange",
          "recommended": "tab:purple", "rotated_delay": "tab:red", "des": "black"}


def _blade_track(loop, gains, mode: str = "blade"):
    loc = root_locus(loop, gains)
    j = [i for i, n in enumerate(loc.labels) if n == mode]
    p = loc.poles_rad_s[:, j]
    return p[np.arange(p.shape[0]), np.argmax(p.imag, axis=1)]  # the pole with Im >= 0


def _tracks(loops: dict, g_max_des: float, n_gains: int, mode: str) -> dict:
    """Each model's (but ``recommended``'s) flap-mode pole [rad/s] at the gains of a figure,
    ``n_gains - 1`` from 0 (excluded) to 1.2 × the discrete-event limit ``g_max_des`` [-]."""
    gains = np.linspace(0.0, 1.2 * g_max_des, n_gains)[1:]
    return {name: _blade_track(lp, gains, mode) for name, lp in loops.items() if name != "recommended"}


#: Gains [-] of the root-locus and the damping figures (see :func:`figure_tracks`).
LOCUS_GAINS = 60
DAMPING_GAINS = 40


def figure_tracks(loops: dict, g_max_des: float, mode: str = "blade") -> dict:
    """What the two figures of :func:`loop_pngs` compute from the linear loops (the costliest
    part): ``{"locus": ..., "damping": ...}``, each ``{name: poles}``, the flap mode ``mode``'s pole
    [rad/s] of each model at the figure's gains (0 to 1.2 × the discrete-event limit ``g_max_des``
    [-]). Given to :func:`root_locus_figure` and :func:`damping_figure` as ``tracks``, the same
    figures as without.

    Parameters
    ----------
    loops : dict
        {name: :class:`~latency_model.control.linear.Loop`} of the study.
    g_max_des : float
        The discrete-event stability limit [-].
    mode : str
        The flap mode of the figures (``LoopStudy.limit_mode``).

    Returns
    -------
    dict
    """
    return {"locus": _tracks(loops, g_max_des, LOCUS_GAINS, mode),
            "damping": _tracks(loops, g_max_des, DAMPING_GAINS, mode)}


def root_locus_figure(loops: dict, g_max_des: float, des_runs=(), *, n_gains: int = LOCUS_GAINS, mode: str = "blade",
                      tracks: dict | None = None):
    """Root locus of the flap mode ``mode`` (``"blade"``, or ``"regressing"``/``"advancing"`` for a
    tip-path-plane loop) against loop gain g, 0 to 1.2 × the discrete-event limit, for each
    linear model in ``loops`` ({name: Loop}), with the discrete-event points (``des_runs``:
    :class:`~latency_model.studies.loop.DesPoint`); ``tracks``: the poles already computed
    (``figure_tracks(...)["locus"]``, the same ``n_gains``) [rad/s]."""
    fig = new_figure(7.0, 5.0)
    ax = fig.add_subplot()
    if tracks is None:
        tracks = _tracks(loops, g_max_des, n_gains, mode)
    for name, p in tracks.items():
        ax.plot(p.real, p.imag / (2 * math.pi), color=COLORS.get(name, "gray"), label=name)
    if des_runs:
        pr = np.array([d.pole_rad_s for d in des_runs])
        ax.plot(pr.real, pr.imag / (2 * math.pi), "o", color=COLORS["des"], mfc="none",
                label="discrete-event loop (identified)")
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("real part σ [rad/s]")
    ax.set_ylabel("damped frequency [Hz]")
    ax.set_title(f"{mode.capitalize()}-mode root locus against loop gain g")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def damping_figure(loops: dict, study, *, n_gains: int = DAMPING_GAINS, tracks: dict | None = None):
    """Blade-mode damping ratio against loop gain: each model's curve, the discrete-event points,
    and each stability limit (``study``: :class:`~latency_model.studies.loop.LoopStudy`);
    ``tracks``: the poles already computed (``figure_tracks(...)["damping"]``, the same
    ``n_gains``) [rad/s]."""

    fig = new_figure(7.0, 4.5)
    ax = fig.add_subplot()
    g_des = study.stable_gain_limit["des"]
    mode = getattr(study, "limit_mode", "blade")
    gains = np.linspace(0.0, 1.2 * g_des, n_gains)[1:]
    if tracks is None:
        tracks = _tracks(loops, g_des, n_gains, mode)
    for name, p in tracks.items():
        z = [Mode.of(mode, s).damping_ratio for s in p]
        ax.plot(gains, z, color=COLORS.get(name, "gray"), label=name)
    if study.des_runs:
        ax.plot([d.gain for d in study.des_runs], [d.damping_ratio for d in study.des_runs], "o",
                color=COLORS["des"], mfc="none", label="discrete-event loop (identified)")
    ax.axvline(g_des, color=COLORS["des"], ls="--", lw=0.8, label=f"discrete-event limit g = {g_des:.3g}")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("loop gain g [-]")
    ax.set_ylabel(f"{mode}-mode damping ratio ζ [-]")
    ax.set_title("Closed-loop damping against loop gain")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def response_figure(model):
    """A discrete-event closed-loop run: the instrumented blade's true flap angle and its
    estimate, and the commanded and servo pitch [deg] against time [s]."""
    fig = new_figure(7.5, 5.0)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    ctl, flap = model.controller, model.flap
    j = 0
    b = ctl.blades[j]
    k = np.arange(flap.k_done + 1)
    t = k * flap.h
    a1.plot(t, np.degrees(flap.beta[k, b]), label="β true (flap model)")
    est = np.array(ctl.estimates[j]).reshape(-1, 3)
    a1.step(est[:, 0], np.degrees(est[:, 1]), where="post", lw=0.8, label="β̂ held estimate")
    a1.set_ylabel("flap angle [deg]")
    a1.legend(fontsize=8)
    u = ctl.update_table(j)
    a2.step(u["t_command_s"], np.degrees(u["u_rad"]), where="post", lw=0.8, label="command u")
    a2.plot(t, np.degrees(ctl.servos[j].theta(t)), label="servo pitch θ")
    a2.set_xlabel("time [s]")
    a2.set_ylabel("pitch [deg]")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    return fig


def frequency_response_figure(fr, models: dict, *, gain: float, axis: int = 0):
    """The discrete-event closed loop's identified frequency response (``fr``:
    :class:`~latency_model.control.des.identify.FrequencyResponse`) against each linear model's
    (``models``: {name: Loop}), test input to flap (β or the test axis's tip-path-plane tilt):
    magnitude [dB] and phase [deg] against frequency [Hz], at loop gain ``gain`` [-]."""

    fig = new_figure(7.5, 6.0)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    f = fr.f_hz
    h = fr.response
    a1.semilogx(f, 20 * np.log10(np.abs(h)), "o", ms=3, mfc="none", color=COLORS["des"],
                label="discrete-event loop (chirp, identified)")
    a2.semilogx(f, np.degrees(np.unwrap(np.angle(h))), "o", ms=3, mfc="none", color=COLORS["des"])
    for name, lp in models.items():
        r = closed_loop_response(lp, gain, f)[:, axis, axis if lp.n_channels > 1 else 0]
        a1.semilogx(f, 20 * np.log10(np.abs(r)), color=COLORS.get(name, "gray"), label=name)
        a2.semilogx(f, np.degrees(np.unwrap(np.angle(r))), color=COLORS.get(name, "gray"))
    a1.set_ylabel("|flap / test input| [dB] (rad/rad)")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency [Hz]")
    a1.set_title(f"Closed-loop response at g = {gain:.3g}")
    a1.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
    return fig


def phase_margin_loss_figure(rows, *, baud_key: str = "uart.baud", spr_key: str = "clock.samples_per_rev",
                             value_key: str = "loop_phase_margin_lost_deg"):
    """Phase margin lost to the data system [deg] against baud [kbaud] (one line per samples/rev)
    and against samples per rev [-] (one line per baud), from rows (dicts: a sweep's, or
    ``{"uart.baud": ..., "clock.samples_per_rev": ..., "loop_phase_margin_lost_deg": ...}``)."""
    fig = new_figure(9.0, 4.0)
    a1, a2 = fig.subplots(1, 2, sharey=True)
    rows = [r for r in rows if r.get(value_key) is not None]
    bauds = sorted({r[baud_key] for r in rows})
    sprs = sorted({r[spr_key] for r in rows})
    for n in sprs:
        pts = sorted((r[baud_key], r[value_key]) for r in rows if r[spr_key] == n)
        a1.plot([b / 1e3 for b, _ in pts], [v for _, v in pts], "o-", label=f"{n} samples/rev")
    for b in bauds:
        pts = sorted((r[spr_key], r[value_key]) for r in rows if r[baud_key] == b)
        a2.plot([n for n, _ in pts], [v for _, v in pts], "s-", label=f"{b / 1e3:g} kbaud")
    a1.set_xlabel("baud [kbaud]")
    a1.set_ylabel("phase margin lost [deg]")
    a2.set_xlabel("samples per rev [-]")
    a2.set_xscale("log", base=2)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("Phase margin the data system costs the law (at the design gain)")
    return fig


def loop_pngs(study, out_dir) -> list[Path]:
    """Write a loop study's ``loop_root_locus.png`` and ``loop_damping.png`` into ``out_dir``.

    Parameters
    ----------
    study : LoopStudy
        The result of :func:`latency_model.studies.loop.loop_study`.
    out_dir : str or Path
        An existing directory.

    Returns
    -------
    list of Path
        The two files written.
    """
    out = Path(out_dir)
    g = study.stable_gain_limit["des"]
    return [write_png(root_locus_figure(study.loops, g, study.des_runs, mode=study.limit_mode),
                      out / "loop_root_locus.png"),
            write_png(damping_figure(study.loops, study), out / "loop_damping.png")]


def _loop_pngs_split(study, out_dir, tracks: dict | None = None) -> list[Path]:
    """:func:`loop_pngs`, the damping figure drawn in a forked child beside the root locus
    (:func:`latency_model.results.files.write_in_parallel`: the same files, in the same order);
    ``tracks``: :func:`figure_tracks` of the study, when already computed."""
    out = Path(out_dir)
    g = study.stable_gain_limit["des"]
    tracks = tracks or {}

    def locus() -> list[Path]:
        return [write_png(root_locus_figure(study.loops, g, study.des_runs, mode=study.limit_mode,
                                            tracks=tracks.get("locus")), out / "loop_root_locus.png")]

    def damping() -> list[Path]:
        return [write_png(damping_figure(study.loops, study, tracks=tracks.get("damping")), out / "loop_damping.png")]

    return write_in_parallel([damping], locus)


def _send(f, obj) -> None:
    """One message to the figures' child: the pickled ``obj``, after its length (8 bytes)."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(len(data).to_bytes(8, "little"))
    f.write(data)
    f.flush()


def _receive(f):
    """The next message :func:`_send` wrote to ``f``, or None at the end of the pipe."""
    head = f.read(8)
    if len(head) < 8:
        return None
    n = int.from_bytes(head, "little")
    data = f.read(n)
    return pickle.loads(data) if len(data) == n else None


def _figures_child(r_study: int, w_paths: int, out_dir: Path) -> None:
    """The figures' child (:class:`LoopPngsBeside`): load matplotlib; then, from the pipe
    ``r_study``, the loops and the discrete-event limit (optional: their :func:`figure_tracks`
    computed while the parent finishes the study) and the study; draw, and write the paths to
    ``w_paths``. The end of the pipe before the study (the parent has none): stop."""
    png_setup()
    with os.fdopen(r_study, "rb") as f:
        msg = _receive(f)
        tracks, key = None, None
        if msg is not None and msg[0] == "limit":
            _, loops, g, mode = msg
            tracks, key = figure_tracks(loops, g, mode), (g, mode, tuple(loops))
            msg = _receive(f)
    if msg is None or msg[0] != "study":
        return
    study = msg[1]
    if key != (study.stable_gain_limit["des"], study.limit_mode, tuple(study.loops)):
        tracks = None  # not the study's loops and limit: drawn from the study alone
    paths = [str(p) for p in _loop_pngs_split(study, out_dir, tracks)]
    os.write(w_paths, json.dumps(paths).encode())


class LoopPngsBeside:
    """:func:`loop_pngs` from a child process forked before the study runs: the child loads
    matplotlib (:func:`~latency_model.plots._figure.png_setup`) while this process computes;
    :meth:`limit_known` gives it the loops and the discrete-event limit as soon as the study has
    them (the child then computes the figures' root loci, :func:`figure_tracks`, while this
    process finishes the study); calling the object sends it the finished study (pickled) and
    returns the paths the child wrote (the two figures drawn side by side, in two processes).
    The same files as :func:`loop_pngs`, which is what runs here instead when the child cannot
    be forked (no ``fork``, one CPU) or fails.

    A context manager: leaving it without a call tells the child to stop, and waits for it.

    Parameters
    ----------
    out_dir : str or Path
        The directory the figures go to (it exists when the object is called).
    """

    def __init__(self, out_dir):
        self.out_dir = Path(out_dir)
        self._pid = None
        if not can_fork():
            return
        flush_streams()
        r_study, w_study = os.pipe()
        self._r_paths, w_paths = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: leaves without the parent's exit handlers
            code = 1
            try:
                silence()  # the parent shows the progress
                os.close(w_study)
                os.close(self._r_paths)
                _figures_child(r_study, w_paths, self.out_dir)
                code = 0
            finally:
                os._exit(code)
        os.close(r_study)
        os.close(w_paths)
        self._w = os.fdopen(w_study, "wb")
        self._pid = pid

    def limit_known(self, loops: dict, g_max_des: float, mode: str) -> None:
        """Hand the child what the figures need as soon as the study has it (a ``loop_study``
        ``on_limit`` callback): the child starts on the figures' root loci meanwhile.

        Parameters
        ----------
        loops : dict
            The study's linear loops, ``{name: Loop}``.
        g_max_des : float
            The discrete-event stable-gain limit [-].
        mode : str
            The flap mode of the figures (``LoopStudy.limit_mode``).
        """
        if self._pid is not None:
            try:
                _send(self._w, ("limit", loops, g_max_des, mode))
            except (pickle.PicklingError, TypeError, AttributeError, OSError):
                pass  # the figures then start from the finished study

    def __call__(self, study) -> list[Path]:
        """Write ``study``'s figures (a :class:`~latency_model.studies.loop.LoopStudy`) and return their paths."""
        if self._pid is not None:
            sent = True
            try:
                _send(self._w, ("study", study))
            except (pickle.PicklingError, TypeError, AttributeError, OSError):
                sent = False  # drawn here instead
            paths = self._finish()
            if sent and paths is not None:
                return paths
        return loop_pngs(study, self.out_dir)

    def _finish(self):
        """Close the pipe to the child and wait for it: the paths it wrote, or None."""
        pid, self._pid = self._pid, None
        try:
            self._w.close()
        except OSError:
            pass
        with os.fdopen(self._r_paths, "rb") as f:
            reply = f.read()
        _, status = os.waitpid(pid, 0)
        if reply and os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
            return [Path(p) for p in json.loads(reply)]
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self._pid is not None:
            self._finish()
        return False
