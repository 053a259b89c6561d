"""Up-front checks of a run: the work it asks for, where it writes, and how it writes.

A scenario can be valid key by key and still ask for more than a machine has: a timing
run of 3600 s free-running at 100 kHz is 3.6e8 frames, 3.6e9 events and hundreds of GB.
:func:`estimate` computes what a run will cost *before* it starts (frames, events, flap
steps, memory) and :func:`check_work` refuses a run beyond :data:`MAX_MEMORY_BYTES`,
:data:`MAX_EVENTS` or :data:`MAX_FLAP_STEPS` unless forced, with the estimate in the
message.

:func:`check_out_dir` checks an output directory before the run (so a bad ``--out`` is
found in a second, not after the simulation), and :func:`atomic_open` writes a file
through a temporary file in the same directory and ``os.replace``: a symbolic link
planted where the file goes is replaced, never followed.

The small argument checks of the command line (:func:`check_duration`,
:func:`check_workers`, :func:`check_scheduler`, :func:`check_vary_items`) live here too,
so ``cli.py`` only calls them. Every check raises
:class:`~latency_model.scenario.ScenarioError` (one line per problem, exit status 2 from
the CLI).

This module imports only the standard library; :mod:`latency_model.scenario` (and so
pydantic) is imported when a check first needs it.
"""

from __future__ import annotations

import math
import os
import socket
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

# -- bounds ----------------------------------------------------------------------------
#: Largest memory a run may ask for without ``--force`` [byte]: 4 GB, a laptop's share.
MAX_MEMORY_BYTES = 4 * 10**9
#: Most SimPy events a run may ask for without ``--force``: about 15 min of wall time at
#: the ~1e5 events/s measured for the paper's rig (30 s = 9,600 frames in about 1 s).
MAX_EVENTS = 10**8

# -- the model's costs -------------------------------------------------------------------
#: SimPy events per frame: 10 (README, "Time and ordering"; 9 without an observer).
EVENTS_PER_FRAME = 10
#: Peak memory per frame of a timing-only run, whole RunResult included [byte].
#: Measured on this project's 2-core machine (Python 3.11, numpy 2, paper rig) with
#: ``python benchmarks/bench_memory.py --durations 30 300 --timing-only`` (2026-12-20):
#: the peak RSS grew 0.088 MiB per simulated second at 320 frames/s, 288 B/frame;
#: rounded up. Scaled by the number of nodes (hub + boards) / 3.
BYTES_PER_FRAME_TIMING = 300
#: Extra peak memory per frame when the physics runs (sensor values, observer estimate,
#: traces table, delay analysis) [byte]. Same benchmark without ``--timing-only``
#: (30, 300, 600 s): 0.231 MiB per simulated second, less the timing share (0.088 MiB/s)
#: and the flap model's archive (4000 steps/s x 10 B = 0.038 MiB/s), is 344 B/frame;
#: rounded up.
BYTES_PER_FRAME_PHYSICS = 400
#: Memory per flap-model step [byte], with the full history (a closed loop): ``FlapModel``
#: holds beta, beta_dot per blade and the pitch attitude, float64, for every step of the
#: run (``physics/flap.py``), and beta_ddot per blade for the latest blocks: 8 + 3 x 8 per
#: blade, rounded up. An open-loop run without inflow keeps a window and archives every
#: m-th step (beta, beta_dot, beta_ddot, pitch attitude; ``physics.flap.archive_stride``):
#: the same bytes over m.
BYTES_PER_FLAP_STEP = 8
BYTES_PER_FLAP_STEP_BLADE = 24
#: Memory of the imports and a short run [byte]: the same benchmarks' intercept at 0 s
#: (65 MiB after the imports, 105 MiB for a run with physics and its analysis), rounded
#: up; a windowed flap model's window (2 x 65536 steps x 8 B per blade) is in it.
BASE_BYTES = 128 * 2**20
#: Most flap-model steps a run may ask for without ``--force``: the steps are computed
#: like events (RK4 in Python, about 1e5 a second), so the same bound.
MAX_FLAP_STEPS = 10**8
#: The run goes on this long after duration_s so frames in flight finish (runner.DRAIN_S) [s].
DRAIN_S = 0.05


@dataclass(frozen=True)
class WorkEstimate:
    """What a run asks for, estimated before it starts.

    Attributes
    ----------
    frames : int
        Sample triggers (each a frame, an overrun or not).
    events : int
        SimPy events (:data:`EVENTS_PER_FRAME` per frame, plus one per 1/rev edge).
    flap_steps : int
        Fixed steps of the flap model (0 for a timing-only run).
    memory_bytes : int
        Peak memory of the whole run, results included [byte].
    what : str
        The run in words (``"a timing run of 3600 s, free-running at 100 kHz"``).
    """

    frames: int
    events: int
    flap_steps: int
    memory_bytes: int
    what: str

    def describe(self) -> str:
        steps = f", {_num(self.flap_steps)} flap steps" if self.flap_steps else ""
        return (f"{self.what} would need about {_bytes(self.memory_bytes)} of memory and "
                f"{_num(self.events)} events ({_num(self.frames)} frames{steps})")

    @property
    def over(self) -> list[str]:
        """The bounds this run is beyond (empty if none)."""
        out = []
        if self.memory_bytes > MAX_MEMORY_BYTES:
            out.append(f"memory > {_bytes(MAX_MEMORY_BYTES)}")
        if self.events > MAX_EVENTS:
            out.append(f"events > {_num(MAX_EVENTS)}")
        if self.flap_steps > MAX_FLAP_STEPS:
            out.append(f"flap steps > {_num(MAX_FLAP_STEPS)}")
        return out


def _num(n: float) -> str:
    return f"{n:,.0f}" if n < 1e6 else f"{n:.2g}".replace("e+0", "e").replace("e+", "e")


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def _hz(f: float) -> str:
    return f"{f / 1e3:.3g} kHz" if f >= 1e3 else f"{f:.3g} Hz"


def _trigger_rate(rpm: float, spr: int, min_rpm: float, fallback_hz: float) -> float:
    """Samples per second at a rotor speed: locked to the 1/rev, or free-running."""
    return spr * rpm / 60.0 if rpm >= min_rpm else fallback_hz


def estimate(scn) -> WorkEstimate:
    """Frames, events, flap steps and peak memory of a run of ``scn`` (a validated
    :class:`~latency_model.scenario.Scenario`), without building anything.

    The trigger rate is integrated over the rotor's speed schedule (piecewise linear,
    trapezoids on every breakpoint plus 4096 points): locked, ``samples_per_rev`` per
    rev; below ``clock.min_rpm``, free-running at ``clock.fallback_hz``. Memory is
    :data:`BASE_BYTES` plus the measured costs per frame and per flap step.
    """
    c, r = scn.clock, scn.rotor
    t_end = scn.duration_s + DRAIN_S
    bps = r.breakpoints()

    def rpm_at(t: float) -> float:
        if t <= bps[0][0]:
            return bps[0][1]
        for (t0, r0), (t1, r1) in zip(bps, bps[1:]):
            if t <= t1:
                return r0 + (r1 - r0) * (t - t0) / (t1 - t0)
        return bps[-1][1]

    n = 4096
    ts = sorted({t_end * i / n for i in range(n + 1)} | {t for t, _ in bps if 0 < t < t_end})
    frames = revs = 0.0
    for a, b in zip(ts, ts[1:]):
        ra, rb = rpm_at(a), rpm_at(b)
        fa = _trigger_rate(ra, c.samples_per_rev, c.min_rpm, c.fallback_hz)
        fb = _trigger_rate(rb, c.samples_per_rev, c.min_rpm, c.fallback_hz)
        frames += 0.5 * (fa + fb) * (b - a)
        revs += 0.5 * (ra + rb) / 60.0 * (b - a)
    frames = math.ceil(frames) + 1
    events = EVENTS_PER_FRAME * frames + math.ceil(revs) + 1
    physics = scn.flap.enabled
    steps = math.ceil((t_end + 0.01) / scn.flap.step_s) + scn.flap.lookahead_steps if physics else 0
    nodes = 1 + len(scn.boards)
    per_frame = BYTES_PER_FRAME_TIMING * nodes / 3 + (BYTES_PER_FRAME_PHYSICS if physics else 0)
    per_step = BYTES_PER_FLAP_STEP + BYTES_PER_FLAP_STEP_BLADE * r.blades
    if physics:
        from latency_model.physics.flap import WINDOW_STEPS, archive_stride
        m = archive_stride(scn.flap.step_s)
        # The windowed history (physics/flap.py): open loop, no inflow, a step fine enough
        # for an archive, and more steps than the window holds.
        if not scn.control.enabled and scn.flap.inflow == "none" and m and steps > WINDOW_STEPS:
            per_step = per_step / m
    memory = BASE_BYTES + frames * per_frame + steps * per_step
    # The run's words: its length, and its trigger rate where it is highest.
    rates = [(_trigger_rate(rp, c.samples_per_rev, c.min_rpm, c.fallback_hz), rp) for _, rp in bps]
    top, rp = max(rates)
    how = f"free-running at {_hz(top)}" if rp < c.min_rpm else f"{_hz(top)} of samples at {rp:g} rpm"
    kind = "a run with physics" if physics else "a timing run"
    step = f", flap step {scn.flap.step_s:g} s" if physics else ""
    what = f"{kind} of {scn.duration_s:g} s, {how}{step},"
    return WorkEstimate(int(frames), int(events), int(steps), int(memory), what)


def check_work(scn, *, force: bool = False) -> WorkEstimate:
    """The :func:`estimate` of ``scn``; raises ``ScenarioError`` if it is beyond a bound
    and ``force`` is false. The message gives the estimate and the way out."""
    est = estimate(scn)
    if est.over and not force:
        from latency_model.scenario import ScenarioError

        raise ScenarioError([f"{est.describe()}: beyond the bound ({', '.join(est.over)}). Shorten duration_s, "
                             f"lower the sample rate or coarsen flap.step_s, or give --force to run it anyway"])
    return est


# -- command-line arguments --------------------------------------------------------------------
def _error(msg: str):
    from latency_model.scenario import ScenarioError

    return ScenarioError([msg])


def check_duration(value: float | None, overrides=None, flag: str = "--duration") -> None:
    """A ``--duration`` must be a finite number of seconds > 0 (NaN and inf refused), and
    must not contradict a ``--set duration_s=...`` (one of them would silently lose)."""
    if value is None:
        return
    if not (math.isfinite(value) and value > 0):
        raise _error(f"{flag} = {value!r}: must be a finite number of seconds > 0")
    if overrides and "duration_s" in overrides and overrides["duration_s"] != value:
        raise _error(f"{flag} = {value:g} and --set duration_s={overrides['duration_s']!r} disagree: give one")


#: Most local worker processes ``--workers`` may ask for.
MAX_WORKERS = 256


def check_workers(value: int | None) -> None:
    if value is not None and not 1 <= value <= MAX_WORKERS:
        raise _error(f"--workers = {value}: must be a whole number from 1 to {MAX_WORKERS}")


#: Dask distributed's address schemes (``distributed.comm``); ``host:port`` means tcp.
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")


def check_scheduler(address: str | None, *, connect_timeout_s: float = 5.0) -> None:
    """A ``--scheduler`` address must be ``SCHEME://HOST:PORT`` (or ``HOST:PORT``) with a
    scheme Dask knows, and for the TCP-based schemes a scheduler must answer there: a
    closed port is refused in a second, with the reason, instead of a timeout traceback."""
    if address is None:
        return
    text = address.strip()
    allowed = (f"allowed: SCHEME://HOST:PORT with SCHEME one of {', '.join(SCHEDULER_SCHEMES)}, "
               f"e.g. tcp://10.0.0.5:8786")
    parts = urlsplit(text if "://" in text else f"tcp://{text}")
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in SCHEDULER_SCHEMES or not parts.hostname or (parts.scheme != "inproc" and port is None):
        raise _error(f"--scheduler = {address!r}: not a scheduler address ({allowed})")
    if parts.scheme in ("tcp", "tls", "ws", "wss"):
        try:
            with socket.create_connection((parts.hostname, port), timeout=connect_timeout_s):
                pass
        except OSError as err:
            reason = err.strerror or str(err) or type(err).__name__
            raise _error(f"--scheduler = {address!r}: cannot connect to a scheduler there ({reason})") from None


def check_vary_items(items: list[str], set_keys=()) -> None:
    """Each ``--vary`` key once, and not also given by ``--set``: a second ``--vary`` of
    the same key would silently replace the first, and a ``--set`` of a varied key would
    silently lose to it."""
    seen: dict[str, str] = {}
    for it in items:
        if "=" not in it:
            continue  # sweep.parse_vary reports it
        k = it.split("=", 1)[0].strip()
        if k in seen:
            vals = ",".join(x.split("=", 1)[1] for x in (seen[k], it))
            raise _error(f"--vary {k} is given twice ({seen[k]!r} and {it!r}): give one --vary per key with "
                         f"all its values, e.g. --vary {k}={vals}")
        if k in set_keys:
            raise _error(f"--vary {k} and --set {k} both set {k}: give it once")
        seen[k] = it


# -- output directory and files ------------------------------------------------------------
def check_out_dir(text: str | os.PathLike | None, flag: str = "--out") -> Path | None:
    """Check an output directory before the run; returns it as a Path.

    Refused: an empty name (``--out ""`` would write into the current directory), an
    existing file or other non-directory, a dangling symbolic link, a directory that
    cannot be written, and a new directory whose nearest existing parent is not a
    writable directory. Nothing is created here.
    """
    if text is None:
        return None
    s = os.fspath(text)
    if not s.strip():
        raise _error(f"{flag} = {s!r}: give a directory name (an empty name would write into the current "
                     f"directory; use {flag} . for that)")
    if "\0" in s:
        raise _error(f"{flag} = {s!r}: a path cannot contain a NUL character")
    p = Path(s)
    if p.is_symlink() and not p.exists():
        raise _error(f"{flag} = {s!r}: a symbolic link to nothing ({os.readlink(p)!r})")
    if p.exists():
        if not p.is_dir():
            raise _error(f"{flag} = {s!r}: exists and is not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise _error(f"{flag} = {s!r}: the directory is not writable")
        return p
    parent = p.absolute().parent
    while not parent.exists() and not parent.is_symlink():
        parent = parent.parent
    if not parent.is_dir():
        raise _error(f"{flag} = {s!r}: cannot create it: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _error(f"{flag} = {s!r}: cannot create it: {parent} is not writable")
    return p


def _file_mode() -> int:
    """The mode ``open()`` would give a new file (0666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextmanager
def atomic_open(path, mode: str = "w", *, encoding: str | None = "utf-8", newline: str | None = None):
    """Open ``path`` for writing without following a symbolic link planted there.

    Writes go to a new temporary file in the same directory (created with ``O_EXCL``, so
    it is never a link), which replaces ``path`` with ``os.replace`` when the ``with``
    block ends without an exception. A symbolic link at ``path`` is replaced by the file;
    its target is never opened. On an exception the temporary file is removed and
    ``path`` is left as it was. ``mode`` is ``"w"`` or ``"wb"``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> (d / "victim").write_text("keep")
    4
    >>> (d / "summary.json").symlink_to(d / "victim")
    >>> with atomic_open(d / "summary.json") as f:
    ...     _ = f.write("{}")
    >>> (d / "victim").read_text(), (d / "summary.json").is_symlink()
    ('keep', False)
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode = {mode!r}: allowed 'w', 'wb'")
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _file_mode())
        if mode == "wb":
            f = os.fdopen(fd, "wb")
        else:
            f = os.fdopen(fd, "w", encoding=encoding, newline=newline)
        with f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text(path, text: str, *, encoding: str = "utf-8") -> Path:
    """``Path.write_text`` that never follows a symbolic link at ``path`` (see :func:`atomic_open`)."""
    with atomic_open(path, "w", encoding=encoding) as f:
        f.write(text)
    return Path(path)


def write_bytes(path, data: bytes) -> Path:
    """``Path.write_bytes`` that never follows a symbolic link at ``path`` (see :func:`atomic_open`)."""
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)
