"""A MATLAB 5 file of a table, as ``scipy.io.savemat`` writes it, without importing SciPy.

The delay table's ``.mat`` is a struct of columns (each a row of doubles, or a cell row of
char rows) and the column names (a char matrix). :func:`write_table_mat` writes exactly the
bytes ``scipy.io.savemat(f, {"<name>": columns, "columns": names})`` writes (format 5, no
compression, one-dimensional arrays as rows, strings as UTF-8; the MAT-File Format of
MathWorks, as SciPy's ``scipy/io/matlab/_mio5.py`` implements it): importing ``scipy.io``
costs about 0.6 s of CPU (it loads ``scipy.sparse``), several times the table's writing.
A table outside what it writes (a field name SciPy would refuse or skip, a value that is
neither a float array nor text) is handed to SciPy itself, so the file, or the error, is
SciPy's either way.
"""

from __future__ import annotations

import os
import struct
import time

import numpy as np

# Data types and array classes of the MAT 5 format (MathWorks, "MAT-File Format", table 1-1 and 1-3;
# scipy/io/matlab/_mio5_params.py).
MI_INT8, MI_INT32, MI_UINT32, MI_DOUBLE, MI_MATRIX, MI_UTF8 = 1, 5, 6, 9, 14, 16
MX_CELL, MX_STRUCT, MX_CHAR, MX_DOUBLE = 1, 2, 4, 6
#: Longest struct field name [characters] without ``long_field_names`` (SciPy's default).
MAX_FIELD_CHARS = 31


def write_table_mat(f, name: str, columns: dict, names: list) -> None:
    """Write ``{name: columns, "columns": names}`` to the binary file ``f`` as
    ``scipy.io.savemat`` does (see the module docstring).

    Parameters
    ----------
    f : binary file
        Open for writing, at its start.
    name : str
        The struct's variable name.
    columns : dict of str to numpy.ndarray
        Field name -> a 1-D float64 array [any unit], or a 1-D object array of str (a cell row).
    names : list of str
        The column names (a char matrix, one name per row, padded with spaces).
    """
    if not _plain(name, columns, names):
        from scipy.io import savemat

        savemat(f, {name: columns, "columns": names})
        return
    f.write(_file_header())
    f.write(_matrix(*_struct(columns), name.encode("latin1")))
    f.write(_matrix(*_char(np.asanyarray(names)), b"columns"))


def _plain(name: str, columns: dict, names: list) -> bool:
    """Whether this writer writes the table as SciPy would (else SciPy writes it)."""
    if not (isinstance(name, str) and name.isascii() and name[:1].isalpha() and columns and names):
        return False
    if not all(type(n) is str for n in names):
        return False
    for k, v in columns.items():
        if not (type(k) is str and k.isascii() and k[:1].isalpha() and len(k) <= MAX_FIELD_CHARS):
            return False
        if not isinstance(v, np.ndarray) or v.ndim != 1:
            return False
        if v.dtype == object:
            if not all(type(x) is str for x in v):
                return False
        elif v.dtype != np.dtype("<f8"):
            return False
    return True


def _file_header() -> bytes:
    """The 128-byte header: its text (with the time it is written), the version and the endian mark."""
    text = f"MATLAB 5.0 MAT-file Platform: {os.name}, Created on: {time.asctime()}".encode("latin1")
    return text[:116].ljust(116, b"\0") + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"


def _element(mdtype: int, data: bytes) -> bytes:
    """A data element: a small one (its tag and up to 4 bytes in 8 bytes), or a tag, the data,
    and zeros to the next multiple of 8 bytes."""
    n = len(data)
    if n <= 4:
        return struct.pack("<I", (n << 16) + mdtype) + data.ljust(4, b"\0")
    return struct.pack("<II", mdtype, n) + data + b"\0" * (-n % 8)


def _matrix(mclass: int, dims: tuple, content: bytes, name: bytes = b"") -> bytes:
    """A miMATRIX element: array flags, dimensions, name (empty below the top), then ``content``."""
    body = (struct.pack("<IIII", MI_UINT32, 8, mclass, 0) + _element(MI_INT32, struct.pack(f"<{len(dims)}i", *dims))
            + _element(MI_INT8, name) + content)
    return struct.pack("<II", MI_MATRIX, len(body)) + body


def _row_dims(n: int) -> tuple:
    """MATLAB's dimensions of a 1-D array of ``n`` values: a row, 0 x 0 when empty."""
    return (1, n) if n else (0, 0)


def _double(arr: np.ndarray) -> tuple:
    """(class, dimensions, content) of a row of doubles."""
    return MX_DOUBLE, _row_dims(arr.size), _element(MI_DOUBLE, arr.tobytes())


def _char(arr: np.ndarray) -> tuple:
    """(class, dimensions, content) of a str array: its characters in a matrix of one row per
    string, padded with spaces, written column by column as UTF-8 (SciPy's ``write_char``)."""
    if arr.size == 0 or np.all(arr == ""):
        return MX_CHAR, (0,) * max(arr.ndim, 2), _element(MI_UTF8, b"")
    dims = [*arr.shape] if arr.shape else [1]
    dims.append(arr.dtype.itemsize // 4)
    chars = np.ndarray(shape=dims, dtype="<U1", buffer=np.ascontiguousarray(arr))
    chars = np.where(chars == "", " ", chars)
    return MX_CHAR, tuple(dims), _element(MI_UTF8, "".join(chars.T.ravel().tolist()).encode("utf-8"))


def _cells(arr: np.ndarray) -> tuple:
    """(class, dimensions, content) of a cell row of strings."""
    return MX_CELL, _row_dims(arr.size), b"".join(_matrix(*_char(np.asanyarray(s))) for s in arr)


def _struct(columns: dict) -> tuple:
    """(class, dimensions, content) of a 1 x 1 struct of the columns: the longest name's
    length + 1, the names (each padded with NULs to it), then each field's matrix."""
    length = max(len(k) for k in columns) + 1
    parts = [_element(MI_INT32, struct.pack("<i", length)),
             _element(MI_INT8, b"".join(k.encode("ascii").ljust(length, b"\0") for k in columns))]
    parts += [_matrix(*(_cells(v) if v.dtype == object else _double(v))) for v in columns.values()]
    return MX_STRUCT, (1, 1), b"".join(parts)
