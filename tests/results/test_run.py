"""A run's result with part of its delay analysis beside, in forked children: the same result."""

import json
from pathlib import Path

import pytest

from latency_model.results.run import run

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper_2011.toml"


def _summary(r) -> str:
    return json.dumps(r.summary.as_dict(), sort_keys=True, default=repr)


@pytest.fixture(scope="module")
def both():
    return run(PAPER, duration_s=3.0, beside=False), run(PAPER, duration_s=3.0, beside=True)


def test_the_analysis_beside_is_the_analysis_here(both):
    here, beside = both
    assert here.delay is not None and beside.delay is not None  # a fitted record, not two errors
    assert _summary(here) == _summary(beside)
    assert here.delay.fr.H.tobytes() == beside.delay.fr.H.tobytes()
    assert here.delay.recommended.tau_s == beside.delay.recommended.tau_s


def test_a_record_that_cannot_be_fitted_says_why_beside_too():
    """A stopped rotor: the fit refuses before it needs the children's values, and their own errors (a
    division by the zero rotor speed) are not raised: the reason is the one without the children."""
    here = run(PAPER, duration_s=0.5, overrides={"rotor.rpm": 0}, beside=False)
    beside = run(PAPER, duration_s=0.5, overrides={"rotor.rpm": 0}, beside=True)
    assert here.delay is None and _summary(here) == _summary(beside)
