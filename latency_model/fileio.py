"""Files in and out: bounded reads of input files, atomic writes of outputs, checks of output directories.

* :func:`read_text_bounded` reads a regular file of bounded size without following it into a FIFO or a
  device (nothing hangs, nothing unbounded is read);
* :func:`atomic_open`, :func:`write_text`, :func:`write_bytes` write through a temporary file in the same
  directory and ``os.replace``, so a symbolic link planted at the destination is replaced, never followed,
  and a failed write leaves the old file as it was; every output of the package goes through them;
* :func:`check_out_dir` checks an output directory before a run starts.

Each problem raises :class:`~latency_model.errors.ScenarioError` naming the path and what is allowed.
"""

from __future__ import annotations

import os
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

from latency_model.errors import ScenarioError


def _error(msg: str) -> ScenarioError:
    return ScenarioError([msg])


#: Largest scenario file read [byte]. The paper's scenario is about 2 kB; a megabyte
#: leaves room for long rpm profiles and comments, and bounds the parse.
MAX_FILE_BYTES = 1 << 20


def read_text_bounded(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``.

    The file is opened without blocking and checked with ``fstat`` on the open
    descriptor (no race between the check and the read): a FIFO, a device such as
    ``/dev/zero``, a socket or a directory is refused without reading from it, so
    nothing hangs; a longer file is refused after ``max_bytes + 1`` bytes, whatever
    its size claims.
    """
    p = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(p, flags)
    except OSError as err:
        raise ScenarioError([f"{p}: cannot read the scenario file ({err.strerror})"]) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                    else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise ScenarioError([f"{p}: is {kind}; a scenario must be a regular TOML file"])
        if st.st_size > max_bytes:
            raise ScenarioError([f"{p}: {st.st_size} bytes; a scenario file may have at most {max_bytes}"])
        chunks, n = [], 0
        while n <= max_bytes:
            b = os.read(fd, max_bytes + 1 - n)
            if not b:
                break
            chunks.append(b)
            n += len(b)
        if n > max_bytes:
            raise ScenarioError([f"{p}: more than {max_bytes} bytes; a scenario file may have at most {max_bytes}"])
    except OSError as err:
        raise ScenarioError([f"{p}: cannot read the scenario file ({err.strerror})"]) from None
    finally:
        os.close(fd)
    raw = b"".join(chunks)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise ScenarioError([f"{p}: not UTF-8 text (byte 0x{raw[err.start]:02x} at line {line}, offset "
                             f"{err.start}); TOML files are UTF-8"]) from None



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

