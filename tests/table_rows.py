"""Delay-table rows for the export tests (the layout of :func:`latency_model.results.delay_row`)."""

from latency_model.results import ROW_KEYS

PAPER_OWN = {"uart.baud": 256000, "clock.samples_per_rev": 64}
#: Half the paper rig's sample interval (1/64 rev at 300 rpm): the hold's share of the delay [s].
HOLD_S = 1.5625e-3


def row(baud, spr, tau_s, *, overruns=0, fitted=True, error=None):
    """A delay-table row (the layout of results.delay_row) with a pure-delay recommendation."""
    r = {"uart.baud": baud, "clock.samples_per_rev": spr, **{k: None for k in ROW_KEYS}}
    r.update(overruns=overruns, slack_s=-85.9e-6 if overruns else 231.5e-6, rev_hz=5.0)
    if fitted:
        r.update(recommended_model="pure_delay", recommended_tau_s=tau_s, recommended_sigma_s=2e-4,
                 recommended_K=0.996, recommended_T_s=None, recommended_discrete_tau_s=tau_s - HOLD_S,
                 recommended_band_lo_hz=0.52, recommended_band_hi_hz=16.1, recommended_reason="pure delay: J = 0.1")
    if error is not None:
        r["error"] = error
    return r
