"""Files in and out: bounded reads of input files, atomic writes of outputs, checks of output directories.

* :func:`read_text_bounded` reads a regular file of bounded size without following it into a FIFO or a
  device (nothing hangs, nothing unbounded is read);
* :func:`atomic_open`, :func:`write_text`, :func:`write_bytes` write through a temporary file in the same
  directory and ``os.replace``, so a symbolic link planted at the destination is replaced, never followed,
  and a failed write leaves the old file as it was; every output of the package goes through them;
* :func:`check_out_dir` checks an output directory before a run starts (its name's length
  included: a component of more than :data:`NAME_MAX` bytes or a path of more than
  :data:`PATH_MAX` is refused with that reason, not an ``OSError``);
* :func:`clear_outputs` and :func:`record_outputs` keep a manifest of the files a command
  wrote into an output directory (:data:`OUTPUT_MANIFEST`), so that a rerun into the same
  directory first removes the files of the run before it (never a mix of two runs) and
  never touches a file the tool did not write;
* :func:`os_error_message` turns an ``OSError`` into one line naming the path.

Each problem raises :class:`~latency_model.errors.ScenarioError` naming the path and what is allowed.
"""

from __future__ import annotations

import json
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



#: Longest file-name component [byte] (Linux ``NAME_MAX``; most file systems).
NAME_MAX = 255
#: Longest path [byte] (Linux ``PATH_MAX``, the terminating NUL excluded).
PATH_MAX = 4095
#: The manifest of the files a command wrote into its output directory (JSON:
#: ``{"format", "command", "files": [relative names]}``; a name ending in ``/`` is a
#: directory of the command's own files).
OUTPUT_MANIFEST = ".latency_model_manifest.json"
#: The manifest's format.
OUTPUT_MANIFEST_FORMAT = "latency_model.outputs/1"


def shown(text) -> str:
    """``text`` with every non-printable character escaped (``\\n``, ``\\x1b``), so
    that a path or a value from the user prints as one inert line."""
    s = str(text)
    return s if s.isprintable() else "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)


def os_error_message(err: OSError, flag: str, out) -> str:
    """One line for an ``OSError`` met writing into ``out`` (the flag, the path, the reason)."""
    # os.replace(temporary, target) names the target second: the file the user asked for.
    path = err.filename2 if getattr(err, "filename2", None) is not None else err.filename
    where = f" {shown(path)}" if path is not None else ""
    reason = err.strerror or type(err).__name__
    if path is not None and Path(os.fsdecode(path)).is_dir() and not Path(os.fsdecode(path)).is_symlink():
        reason = f"{reason}: a directory is where this file belongs"
    return f"{flag} {shown(out)}: cannot write{where} ({reason})"


def _check_length(s: str, flag: str) -> None:
    raw = os.fsencode(s)
    if len(raw) > PATH_MAX:
        raise _error(f"{flag} = {shown(s[:40])}... ({len(raw)} bytes): the path is too long (allowed at most "
                     f"{PATH_MAX} bytes)")
    for part in raw.split(b"/"):
        if len(part) > NAME_MAX:
            raise _error(f"{flag} = {shown(s[:40])}...: a component of {len(part)} bytes "
                         f"({shown(os.fsdecode(part[:20]))}...) is too long (allowed at most {NAME_MAX} bytes "
                         f"per name)")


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
    _check_length(s, flag)
    try:
        return _check_out_path(s, flag)
    except OSError as err:  # a loop of links, a permission denied on a parent, ...
        raise _error(f"{flag} = {s!r}: cannot use it ({err.strerror or type(err).__name__})") from None


def _check_out_path(s: str, flag: str) -> Path:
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



def _read_manifest(out: Path) -> dict | None:
    """The output manifest in ``out`` if it is one (a table with a list of relative names),
    else None: a missing, unreadable or tampered manifest lists nothing to remove."""
    m = out / OUTPUT_MANIFEST
    if m.is_symlink() or not m.is_file():
        return None
    try:
        data = json.loads(read_text_bounded(m))
    except (ScenarioError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != OUTPUT_MANIFEST_FORMAT:
        return None
    files = data.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return data


def _ours(name: str) -> bool:
    """A manifest entry names a file inside the directory (no absolute path, no ``..``)."""
    parts = name.rstrip("/").split("/")
    return bool(name) and not name.startswith("/") and all(p not in ("", ".", "..") for p in parts)


def clear_outputs(out_dir, *, keep_if: str | None = None) -> list[str]:
    """Remove from ``out_dir`` the files the previous command wrote there (its manifest's),
    and the manifest.

    Only names the manifest lists are removed, and only regular files and symbolic links
    (a link is removed, never followed); a directory entry (``points/``) loses its
    ``*.json`` files and is removed when empty. Files the tool did not write stay.

    Parameters
    ----------
    out_dir : path
        The output directory (need not exist).
    keep_if : str, optional
        A command whose outputs are kept (``"sweep"``: a sweep resumes from its own files).

    Returns
    -------
    list of str
        The names removed.
    """
    out = Path(out_dir)
    data = _read_manifest(out) if out.is_dir() else None
    if data is None or (keep_if is not None and data.get("command") == keep_if):
        return []
    removed = []
    for name in data["files"]:
        if not _ours(name):
            continue
        p = out / name.rstrip("/")
        if name.endswith("/"):
            if p.is_dir() and not p.is_symlink():
                for f in p.glob("*.json"):
                    if f.is_file() or f.is_symlink():
                        f.unlink()
                try:
                    p.rmdir()
                except OSError:
                    pass  # not empty: files the tool did not write stay
                removed.append(name)
        elif p.is_symlink() or p.is_file():
            p.unlink()
            removed.append(name)
    (out / OUTPUT_MANIFEST).unlink()
    return removed


def record_outputs(out_dir, paths, command: str) -> Path:
    """Write the manifest of the files ``command`` wrote into ``out_dir`` (atomically).

    Parameters
    ----------
    out_dir : path
        The output directory.
    paths : iterable of path or str
        The files written (inside ``out_dir``); a str ending in ``/`` is a directory of
        the command's own files.
    command : str
        The command that wrote them (``run``, ``table``, ``sweep``, ...).

    Returns
    -------
    Path
        The manifest.
    """
    out = Path(out_dir)
    names = []
    for p in paths:
        tail = "/" if isinstance(p, str) and p.endswith("/") else ""
        try:
            rel = Path(p).absolute().relative_to(out.absolute()).as_posix()
        except ValueError:
            continue  # not inside out_dir
        if rel + tail not in names:
            names.append(rel + tail)
    body = {"format": OUTPUT_MANIFEST_FORMAT, "command": command, "files": names}
    return write_text(out / OUTPUT_MANIFEST, json.dumps(body, indent=1) + "\n")


# -- TOML out -------------------------------------------------------------------------------------------
_BARE_KEY = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


def _toml_key(key: str) -> str:
    return key if key and set(key) <= _BARE_KEY else json.dumps(key, ensure_ascii=False)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)  # finite: a scenario refuses NaN and inf; repr is exact and valid TOML
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # JSON's escapes are TOML's basic-string escapes
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items() if x is not None) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"{type(v).__name__} has no TOML form")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _toml_lines(table: dict, path: tuple) -> list[str]:
    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items()
             if v is not None and not isinstance(v, dict) and not _is_table_array(v)]
    for k, v in table.items():
        name = ".".join(_toml_key(p) for p in (*path, k))
        if isinstance(v, dict):
            lines += ["", f"[{name}]", *_toml_lines(v, (*path, k))]
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{name}]]", *_toml_lines(item, (*path, k))]
    return lines


def to_toml(table: dict) -> str:
    """A mapping of plain JSON types as a TOML document: scalars and arrays as ``key = value``, mappings as
    ``[tables]``, lists of mappings as ``[[arrays of tables]]``; None values are left out (TOML has no null).

    Parameters
    ----------
    table : dict
        Keys are strings; values are None, booleans, finite numbers, strings, lists and mappings of them.

    Returns
    -------
    str
        A document that ``tomllib.loads`` reads back as ``table`` without its None values.

    Examples
    --------
    >>> print(to_toml({"name": "x", "rotor": {"rpm": 300.0, "rpm_profile": None}, "boards": [{"name": "a"}]}))
    name = "x"
    <BLANKLINE>
    [rotor]
    rpm = 300.0
    <BLANKLINE>
    [[boards]]
    name = "a"
    <BLANKLINE>
    """
    return "\n".join(_toml_lines(table, ())).lstrip("\n") + "\n"
