"""Results of a run, one job per module.

* :mod:`.run`: :class:`RunResult`, the typed result of a run (frames, traces, summary,
  delay report) and its ``write`` / ``plot`` methods;
* :mod:`.timing`: the timing summary (statistics, link use, limits);
* :mod:`.table`: the delay table's schema (:data:`ROW_KEYS`, :func:`delay_row`);
* :mod:`.text`: terminal rendering;
* :mod:`.files`: file writing.

The delay analysis itself is :mod:`latency_model.delay` (a typed
:class:`~latency_model.delay.report.DelayReport`); figures are :mod:`latency_model.plots`.
"""

from latency_model.results.files import clean_json
from latency_model.results.run import RunResult
from latency_model.results.table import ROW_KEYS, delay_row
from latency_model.results.text import format_delay_table, format_recommended, format_summary
from latency_model.results.timing import ideal_params, summarize

__all__ = ["ROW_KEYS", "RunResult", "clean_json", "delay_row", "format_delay_table", "format_recommended",
           "format_summary", "ideal_params", "summarize"]
