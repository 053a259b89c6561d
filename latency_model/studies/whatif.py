"""Full-rotor what-ifs: instrument 1-8 blades on one shared databus or on one hub port per blade, and find
the minimum baud and the binding link from the model itself.

:func:`rotor_layout` writes the scenario (as a dict, ready for :func:`latency_model.run`); :func:`min_baud` is
the budget's own minimum-baud search (:mod:`latency_model.studies.budget.search`) on that layout. Nothing here
is a closed form: the answers come out of the simulated timeline.
"""

from __future__ import annotations

import copy
import math

from latency_model.studies.budget.search import Budget

LAYOUTS = ("one_bus", "port_per_blade")


def rotor_layout(n_blades: int, layout: str, *, baud: float = 256000.0, duration_s: float = 30.0,
                 base: dict | None = None) -> dict:
    """A scenario dict: ``n_blades`` blades, each with the paper's pair of boards (a shaft
    board at 1.1/1.9 in and a blade board at 6.85/7.75 in, two 3-axis accelerometers each),
    all on one databus (``one_bus``) or one hub port per blade (``port_per_blade``).

    ``base`` (a scenario dict) gives every other section.

    Examples
    --------
    >>> d = rotor_layout(2, "port_per_blade")
    >>> [b["port"] for b in d["boards"]], [p["name"] for p in d["hub"]["ports"]]
    (['port1', 'port1', 'port2', 'port2'], ['port1', 'port2'])
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout = {layout!r}: allowed 'one_bus', 'port_per_blade'")
    if not 1 <= n_blades <= 8:
        raise ValueError(f"n_blades = {n_blades}: allowed 1..8")
    d = copy.deepcopy(base) if base else {}
    boards = []
    for k in range(1, n_blades + 1):
        port = "databus" if layout == "one_bus" else f"port{k}"
        boards += [{"name": f"shaft{k}", "mount": "shaft", "blade": k, "stations_in": [1.1, 1.9], "port": port},
                   {"name": f"blade{k}", "mount": "blade", "blade": k, "stations_in": [6.85, 7.75], "port": port}]
    ports = [{"name": "databus"}] if layout == "one_bus" else [{"name": f"port{k}"} for k in range(1, n_blades + 1)]
    d.setdefault("rotor", {})["blades"] = n_blades
    d.setdefault("uart", {})["baud"] = baud
    hub = d.setdefault("hub", {})
    hub["ports"] = ports
    hub.pop("relay", None)  # auto: byte with one port, packet with several
    d["boards"] = boards
    d["duration_s"] = duration_s
    return d



def min_baud(d: dict, rel_tol: float = 1e-4) -> float:
    """Smallest common baud of every link at which the layout's cycle fits for ever [bit/s] (ideal baud
    clock): :meth:`latency_model.studies.budget.search.Budget.min_baud` on the scenario dict ``d``, the same
    discrete-event probes and the same judge as ``latency-model budget``; ``inf`` if none fits.

    Parameters
    ----------
    d : dict
        A scenario mapping (e.g. from :func:`rotor_layout`).
    rel_tol : float
        Relative width of the final bracket [-].

    Returns
    -------
    float
        The minimum baud [bit/s], or ``inf``.
    """
    value = Budget(d).min_baud(rel_tol=rel_tol).value
    return math.inf if value is None else value


def binding_link(summary: dict) -> str:
    """The link with the most wire time per frame (``bytes_per_frame`` x its byte time):
    the one the cycle waits on at the minimum baud when the others run in its shadow."""
    links = summary["links"]
    baud = summary["baud_actual"]
    byte_s = {}
    for name in links:
        b = baud["slipring"] if name == "slipring" else baud["databus"]
        byte_s[name] = b["byte_s"]
    return max(links, key=lambda n: links[n]["bytes_per_frame"] * byte_s[n])
