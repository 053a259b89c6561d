"""The delay table's MATLAB file (studies.sweep.matfile): the bytes scipy.io.savemat writes, without SciPy."""

import io
import warnings
from unittest import mock

import numpy as np
import pytest
from scipy.io import loadmat, savemat

from latency_model.studies.sweep import matfile

#: A fixed header time, so that the two files can be compared whole.
ASCTIME = "Mon Dec 21 12:00:00 2026"

CASES = {
    "faults' table": ({"run": np.array(["baseline", "faulted"], dtype=object),
                       "recommended_tau_s": np.array([7.25e-4, np.nan]), "overruns": np.array([0.0, 3.0])},
                      ["run", "recommended_tau_s", "overruns"]),
    "no rows": ({"a": np.array([], dtype=float), "b": np.array([], dtype=object)}, ["a", "b"]),
    "empty strings": ({"a": np.array(["", "x", ""], dtype=object), "bb": np.array(["", ""], dtype=object),
                       "c": np.arange(3.0)}, ["a", "bb", "c"]),
    "short strings and names": ({"q": np.array(["ab", "abcd", "abcde"], dtype=object)}, ["q", "r", "sss"]),
    "UTF-8": ({"abc": np.array(["h\u00e9llo \u03b2", "a\u00e9b"], dtype=object)}, ["abc \u00e9", "\u03b2"]),
    "longest field name": ({"x" * 31: np.array([1.0, -0.0, np.inf])}, ["x" * 31]),
    "many values": ({"v": np.linspace(0.0, 1.0, 1001), "w": np.array([str(i) for i in range(100)], dtype=object)},
                    ["v", "w"]),
}


def _written(write, columns, names) -> bytes:
    f = io.BytesIO()
    with mock.patch("time.asctime", return_value=ASCTIME):
        write(f, columns, names)
    return f.getvalue()


def _scipy(f, columns, names):
    savemat(f, {"delay_table": columns, "columns": names})


def _ours(f, columns, names):
    matfile.write_table_mat(f, "delay_table", columns, names)


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_the_file_is_savemat_s_byte_for_byte(case):
    columns, names = CASES[case]
    ours = _written(_ours, columns, names)
    assert ours == _written(_scipy, columns, names)
    assert ours[:116].rstrip(b"\0").decode().endswith(ASCTIME)
    back = loadmat(io.BytesIO(ours))
    assert [n.rstrip() for n in back["columns"]] == names
    for k, v in columns.items():
        got = back["delay_table"][k][0, 0]
        if v.dtype == object:
            assert [(c[0] if c.size else "") for c in got.ravel()] == list(v)
        else:
            np.testing.assert_array_equal(got.ravel(), v)


def _outcome(write, columns, names):
    """The bytes written, or the error raised (its type and text)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (SciPy warns of a field it skips)
        try:
            return _written(write, columns, names)
        except Exception as err:  # noqa: BLE001 -- compared below
            return type(err), str(err)


@pytest.mark.parametrize("columns, written", [
    ({"1st": np.array([1.0]), "b": np.array([2.0])}, True),  # SciPy skips a field that starts with a digit
    ({"a": np.array([1, 2])}, True),                          # integers: SciPy's int64 class
    ({"a": np.array([1.0]), "b": np.array([None], dtype=object)}, False),  # SciPy refuses None
    ({"x" * 32: np.array([1.0])}, False),                     # SciPy refuses a name over 31 characters
    ({}, True)], ids=["digit", "int64", "None", "long name", "no columns"])
def test_what_it_does_not_write_is_scipy_s_file_or_error(columns, written):
    names = list(columns) or ["x"]
    ours = _outcome(_ours, columns, names)
    assert ours == _outcome(_scipy, columns, names)
    assert isinstance(ours, bytes) is written


def test_a_field_name_scipy_refuses_is_its_error():
    columns = {"x" * 32: np.array([1.0])}
    with pytest.raises(ValueError, match="Field names are restricted to 31 characters"):
        _written(_ours, columns, list(columns))
