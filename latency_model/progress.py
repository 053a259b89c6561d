"""What a long computation is doing, told to whoever shows it (the command line's progress bar).

A study calls :func:`step` at each unit of its work ("closed-loop run at gain 1.25"); nothing
happens unless its caller installed a reporter with :func:`reporting`. The command line does,
on a terminal and without ``-q`` (:mod:`latency_model.cli`); a library call, a test or a sweep
worker shows nothing and pays one global look-up per step.

Examples
--------
>>> seen = []
>>> with reporting(lambda text, n: seen.append((text, n))):
...     step("open-loop run")
...     step("closed-loop run at gain 1.25", 2)
>>> step("not shown")
>>> seen
[('open-loop run', 1), ('closed-loop run at gain 1.25', 2)]
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

_REPORTER: Callable[[str, int], None] | None = None


@contextmanager
def reporting(reporter: Callable[[str, int], None] | None) -> Iterator[None]:
    """Send every :func:`step` inside the ``with`` block to ``reporter(text, n)`` (None: to nobody).

    Parameters
    ----------
    reporter : callable or None
        Called with what is being done (a short phrase) and how many units of work it is [-].
    """
    global _REPORTER
    before, _REPORTER = _REPORTER, reporter
    try:
        yield
    finally:
        _REPORTER = before


def step(text: str, n: int = 1) -> None:
    """Tell the reporter (if any) that ``text`` is being done, ``n`` units of work [-]."""
    if _REPORTER is not None:
        _REPORTER(text, n)


def silence() -> None:
    """Drop the reporter for the rest of this process (a forked child: its parent shows the bar)."""
    global _REPORTER
    _REPORTER = None
