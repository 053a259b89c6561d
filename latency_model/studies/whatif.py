"""Full-rotor what-ifs (issue 11): instrument 1-8 blades on one shared databus or on one
hub port per blade, and find the minimum baud and the binding link from the model itself.

:func:`rotor_layout` writes the scenario (as a dict, ready for :func:`latency_model.run`);
:func:`min_baud` bisects the common baud of every link on short timing-only runs until
the cycle just fits (no overrun, every frame at the host within its sample period).
Nothing here is a closed form: the answers come out of the simulated timeline.
"""

from __future__ import annotations

import copy

from latency_model.runner import Model
from latency_model.scenario import from_dict

LAYOUTS = ("one_bus", "port_per_blade")

#: Short timing-only runs are enough: the undisturbed cycle repeats every frame [s].
PROBE_DURATION_S = 0.03


def rotor_layout(n_blades: int, layout: str, *, baud: float = 256000.0, duration_s: float = 30.0,
                 base: dict | None = None) -> dict:
    """A scenario dict: ``n_blades`` blades, each with the paper's pair of boards (a shaft
    board at 1.1/1.9 in and a blade board at 6.85/7.75 in, two 3-axis accelerometers each),
    all on one databus (``one_bus``) or one hub port per blade (``port_per_blade``).

    ``base`` (a scenario dict) gives every other section.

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


def fits(d: dict, baud: float) -> bool:
    """Whether the cycle of scenario dict ``d`` fits its sample period at ``baud`` on every
    link (ideal baud clock): no overrun, and every frame complete at the host before the
    next trigger."""
    probe = copy.deepcopy(d)
    probe["duration_s"] = PROBE_DURATION_S
    probe.setdefault("flap", {})["enabled"] = False
    probe.setdefault("uart", {}).update({"baud": baud, "brg_mode": "exact"})
    probe.pop("links", None)
    m = Model(from_dict(probe))
    m.run()
    f = m.frames
    n = f.n
    if n < 2 or m.hub.overruns:
        return False
    trig = f.trigger_s[:n]
    host = f.host_frame_s[:n]
    period = min(b - a for a, b in zip(trig, trig[1:]))
    return all(h == h and h - t <= period for t, h in zip(trig[:-1], host[:-1]))


def min_baud(d: dict, lo: float = 9600.0, hi: float = 10e6, rel_tol: float = 1e-4) -> float:
    """Smallest common baud at which :func:`fits` holds [bit/s] (bisection; ``inf`` if
    not even ``hi`` fits)."""
    if not fits(d, hi):
        return float("inf")
    while hi / lo > 1 + rel_tol:
        mid = (lo * hi) ** 0.5
        if fits(d, mid):
            hi = mid
        else:
            lo = mid
    return hi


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
