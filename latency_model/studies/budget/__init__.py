"""Budget studies: what fits, by how much, and what sets the limit.

* :mod:`.steady` — the steady state of the locked cycle (pure arithmetic);
* :mod:`.analytic` — limits from that closed form (what ``run`` prints);
* :mod:`.probe` — one discrete-event run judged for feasibility, with its margins;
* :mod:`.search` — the limits found on the discrete-event model (``latency-model budget``).
"""
