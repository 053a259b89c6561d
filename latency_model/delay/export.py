"""The estimator's equivalent model, written out for a control designer's simulation.

The recommended equivalent of the estimator is either a pure delay ``K e^{−τs}``
(kind ``"pure_delay"``) or a low-order equivalent system (LOES) ``K e^{−τs} / (Ts + 1)``
(kind ``"loes"``). :class:`EquivalentModel` holds one, with the simulation it is for:

- ``"continuous"``: the hold is *included* in τ, for a continuous-time simulation that
  sees the held estimate;
- ``"discrete"``: the hold is *excluded*, for a discrete control law updated at each new
  estimate (its own sample-and-hold supplies the rest).

Use one or the other, never both: that would count the hold twice.

python-control has no pure time delay (python-control issue #628 on GitHub), so :func:`transfer_function`
replaces ``e^{−τs}`` by a Padé approximant (:func:`latency_model.delay.pade.pade_coefficients`, the
one implementation, also behind the run summary's ``pade`` entry) whose phase error up to 2/rev is
given by :func:`pade_phase_error_deg`. :func:`write_exports` writes every model as JSON, as
an importable Python module (python-control and numpy only) and as a script for MATLAB and GNU
Octave (the Padé models in both; the exact ``'InputDelay'`` in MATLAB only, since Octave's ``tf``
has none; the Simulink *Transport Delay* value). Every float is written with ``repr``, so the
three files hold the same numbers exactly.

A table of runs exports one model per simulation form of each :class:`Configuration`, named
by its varied settings (:func:`configuration_names`: ``uart_baud_256000__spr_64_continuous``);
configurations that offer no model (they overran, or were not fitted) are listed with the
reason, and the files state the rule that chose the recommended one.

python-control is imported inside the functions that need it, not with this module.
"""

from __future__ import annotations

import hashlib
import json
import keyword
import math
import re
from dataclasses import asdict, dataclass, field
from numbers import Real
from pathlib import Path

import numpy as np

from latency_model.delay.pade import PADE_TOL_DEG, lowest_pade_order, pade_coefficients, pade_phase_error_deg
from latency_model.fileio import atomic_open

#: The allowed values of :attr:`EquivalentModel.kind`.
KINDS = ("pure_delay", "loes")
#: The allowed values of :attr:`EquivalentModel.simulation`.
SIMULATIONS = ("continuous", "discrete")
#: The Padé orders that are exported [-].
PADE_ORDERS = (1, 2, 3)
#: The files :func:`write_exports` writes, in the order it returns them.
EXPORT_FILES = ("equivalent_model.json", "equivalent_model.py", "equivalent_model.m")

_HOLD = {
    "continuous": ("included", "for a continuous-time simulation that sees the held estimate: the "
                   "zero-order hold of the estimate is already in tau, do not add one"),
    "discrete": ("excluded", "for a discrete control law updated at each new estimate: the hold is "
                 "not in tau, the sample-and-hold of the discrete simulation supplies it"),
}


def _finite(field: str, value, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    allowed = "a finite real number" + (" or None" if allow_none else "")
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{field}={value!r}: must be {allowed}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{field}={value!r}: must be {allowed}")
    return x


@dataclass(frozen=True, kw_only=True)
class EquivalentModel:
    """An equivalent model of the estimator, ``K e^{−τs}`` or ``K e^{−τs} / (Ts + 1)``.

    Parameters
    ----------
    kind : str
        ``"pure_delay"`` (``K e^{−τs}``) or ``"loes"`` (``K e^{−τs} / (Ts + 1)``).
    tau_s : float
        Delay τ [s], finite, >= 0.
    sigma_s : float or None
        1σ uncertainty of ``tau_s`` [s], finite, >= 0; None when unknown.
    K : float, default 1.0
        Gain [-], finite, non-zero.
    T_s : float or None, default None
        LOES lag T [s]: finite and > 0 for ``"loes"``, None for ``"pure_delay"``.
    band_hz : tuple of float, default (0.0, 0.0)
        Frequency band where the model holds [Hz], ``0 <= low <= high``, finite.
    reason : str, default ""
        One printable line: why this model.
    simulation : str, default "continuous"
        The simulation it is for: ``"continuous"`` (hold included: a continuous-time
        simulation that sees the held estimate) or ``"discrete"`` (hold excluded: a
        discrete control law updated at each new estimate).
    rev_hz : float or None, default None
        Rotor 1/rev frequency [Hz], finite, > 0, for the 2/rev Padé checks; None when unknown.

    Raises
    ------
    ValueError
        Naming the field, its value and what is allowed.

    Notes
    -----
    Numbers (numpy scalars included) are stored as Python floats, so that their ``repr``
    is a plain literal in every exported file.
    """

    kind: str
    tau_s: float
    sigma_s: float | None
    K: float = 1.0
    T_s: float | None = None
    band_hz: tuple[float, float] = (0.0, 0.0)
    reason: str = ""
    simulation: str = "continuous"
    rev_hz: float | None = None

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        if self.kind not in KINDS:
            raise ValueError(f"kind={self.kind!r}: must be one of {', '.join(map(repr, KINDS))}")
        if self.simulation not in SIMULATIONS:
            raise ValueError(f"simulation={self.simulation!r}: must be one of "
                             f"{', '.join(map(repr, SIMULATIONS))}")
        tau = _finite("tau_s", self.tau_s)
        if tau < 0:
            raise ValueError(f"tau_s={self.tau_s!r}: must be >= 0 s")
        put("tau_s", tau)
        sigma = _finite("sigma_s", self.sigma_s, allow_none=True)
        if sigma is not None and sigma < 0:
            raise ValueError(f"sigma_s={self.sigma_s!r}: must be >= 0 s or None")
        put("sigma_s", sigma)
        K = _finite("K", self.K)
        if K == 0:
            raise ValueError(f"K={self.K!r}: must be a finite non-zero number")
        put("K", K)
        if self.kind == "loes":
            if self.T_s is None:
                raise ValueError("T_s=None: kind 'loes' needs a lag T_s > 0 s")
            T = _finite("T_s", self.T_s)
            if not T > 0:
                raise ValueError(f"T_s={self.T_s!r}: must be > 0 s for kind 'loes'")
            put("T_s", T)
        elif self.T_s is not None:
            raise ValueError(f"T_s={self.T_s!r}: must be None for kind 'pure_delay' (no lag)")
        try:
            lo, hi = self.band_hz
        except (TypeError, ValueError):
            raise ValueError(f"band_hz={self.band_hz!r}: must be a pair (low, high) in Hz") from None
        lo, hi = _finite("band_hz[0]", lo), _finite("band_hz[1]", hi)
        if not 0 <= lo <= hi:
            raise ValueError(f"band_hz={self.band_hz!r}: must satisfy 0 <= low <= high [Hz]")
        put("band_hz", (lo, hi))
        if not isinstance(self.reason, str) or not self.reason.isprintable():
            raise ValueError(f"reason={self.reason!r}: must be one line of printable text")
        rev = _finite("rev_hz", self.rev_hz, allow_none=True)
        if rev is not None and not rev > 0:
            raise ValueError(f"rev_hz={self.rev_hz!r}: must be > 0 Hz or None")
        put("rev_hz", rev)

    @property
    def check_frequency_hz(self) -> float | None:
        """2/rev [Hz], the frequency up to which Padé approximants are checked; None without ``rev_hz``."""
        return None if self.rev_hz is None else 2.0 * self.rev_hz

    @property
    def hold(self) -> str:
        """``"included"`` (continuous simulation) or ``"excluded"`` (discrete) [-]."""
        return _HOLD[self.simulation][0]

    def response(self, f_hz) -> np.ndarray:
        """Exact frequency response ``K e^{−jωτ} / (jωT + 1)`` at ``f_hz`` [Hz] (complex, [-])."""
        w = 2 * np.pi * np.asarray(f_hz, dtype=float)
        lag = 1.0 if self.T_s is None else 1j * w * self.T_s + 1.0
        return self.K * np.exp(-1j * w * self.tau_s) / lag


def _rational(model: EquivalentModel) -> tuple[list[float], list[float]]:
    return [model.K], ([1.0] if model.T_s is None else [model.T_s, 1.0])


def transfer_function(model: EquivalentModel, pade_order: int | None = None):
    """The model as a python-control ``TransferFunction``: ``K/(Ts + 1)`` (or ``K``) times a Padé approximant.

    Parameters
    ----------
    model : EquivalentModel
        The model; ``K``, ``T_s`` and ``tau_s`` are used, and ``rev_hz`` when the order
        is chosen.
    pade_order : int or None
        Order of the Padé approximant of ``e^{−τs}``, 1 to 10 [-]. None: the lowest order in
        ``PADE_ORDERS`` whose phase error up to 2/rev is <= ``PADE_TOL_DEG`` (1°), or 3 if
        none is; this needs ``model.rev_hz``.

    Returns
    -------
    control.TransferFunction
        Continuous time, s in rad/s.

    Raises
    ------
    ValueError
        ``pade_order`` None with ``model.rev_hz`` None, or an order outside 1 to 10.
    """
    import control

    if pade_order is None:
        if model.check_frequency_hz is None:
            raise ValueError("pade_order=None needs model.rev_hz (to check the phase error to 2/rev); "
                             "give rev_hz or an integer pade_order >= 1")
        pade_order = lowest_pade_order(model.tau_s, model.check_frequency_hz, orders=PADE_ORDERS) \
            or PADE_ORDERS[-1]
    num, den = pade_coefficients(model.tau_s, pade_order)
    rnum, rden = _rational(model)
    return control.tf(rnum, rden) * control.tf(num, den)


# --------------------------------------------------------------------------- configurations

#: Short names of long dotted keys in configuration names (:func:`configuration_names`);
#: any other key is spelt out, its dots as underscores (``uart.baud`` -> ``uart_baud``).
KEY_ALIASES = {"clock.samples_per_rev": "spr", "rotor.rpm": "rpm", "rotor.blades": "blades"}
#: Longest model name [characters]: MATLAB names hold at most 63 (``namelengthmax``), and the
#: longest variable an export derives from a model name adds 26 (``_pade3_max_phase_error_deg``).
MAX_NAME_CHARS = 37
#: Longest configuration name [characters]: a model name is ``<configuration>_<simulation>``,
#: and ``_continuous`` takes 11 of :data:`MAX_NAME_CHARS`.
MAX_CONFIGURATION_CHARS = MAX_NAME_CHARS - len("_continuous")
#: The name of the one configuration of a table with no varied keys.
NO_VARIED_KEYS = "scenario"
#: Hex digits of the hash that keeps a shortened or repeated configuration name unique.
_HASH_CHARS = 6

_NAME_RE = re.compile(rf"[a-z][a-z0-9_]{{0,{MAX_NAME_CHARS - 1}}}")
_CONFIGURATION_RE = re.compile(rf"[a-z][a-z0-9_]{{0,{MAX_CONFIGURATION_CHARS - 1}}}")


def _token(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def _value_token(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        s = str(int(v))
    elif isinstance(v, (float, np.floating)):
        s = repr(float(v))
        s = s[:-2] if s.endswith(".0") else s
    else:
        return _token(v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str)) or "empty"
    # a number: "-" as "m", "." as "p" (−2.5e-05 -> m2p5em05), so that no two numbers share a name
    return s.lower().replace("-", "m").replace("+", "").replace(".", "p")


def _hashed(name: str, values: dict, salt: str = "") -> str:
    """``name`` cut to its leading whole settings that fit, then ``__`` and a hash of ``values``."""
    digest = hashlib.sha256((json.dumps(values, sort_keys=True, default=str) + salt).encode()).hexdigest()
    room = MAX_CONFIGURATION_CHARS - _HASH_CHARS - len("__")
    kept = ""
    for part in name.split("__"):
        longer = part if not kept else f"{kept}__{part}"
        if len(longer) > room:
            break
        kept = longer
    return f"{kept or name[:room].rstrip('_')}__{digest[:_HASH_CHARS]}"


def configuration_names(configurations: list[dict]) -> list[str]:
    """A safe, unique identifier for each configuration of a table, from its varied settings.

    Each setting is ``<key>_<value>``, settings joined by ``__``, in the order given:
    ``{"uart.baud": 256000, "clock.samples_per_rev": 64}`` is ``uart_baud_256000__spr_64``.
    A key is its :data:`KEY_ALIASES` entry, or spelt out (lower case, anything but a letter
    or a digit as ``_``); a number keeps its digits, with ``m`` for a minus sign and ``p``
    for the decimal point (``-2.5`` -> ``m2p5``; ``300.0`` -> ``300``); text is spelt out
    like a key; ``True`` is ``true``. A name longer than :data:`MAX_CONFIGURATION_CHARS`
    (26), or one two configurations would share, keeps the leading settings that fit and
    ends in ``__`` and 6 hex digits of SHA-256 of its settings (the settings themselves are
    in every export).
    With no varied keys the name is :data:`NO_VARIED_KEYS` (``"scenario"``).

    Parameters
    ----------
    configurations : list of dict
        Per configuration, dotted key -> value (bool, int, float, str, or a JSON value).

    Returns
    -------
    list of str
        One name per configuration, in order, each matching ``[a-z][a-z0-9_]*`` and at most
        26 characters, all different.

    Examples
    --------
    >>> configuration_names([{"uart.baud": 256000, "clock.samples_per_rev": 64},
    ...                      {"rotor.rpm": 297.5, "rotor.blades": 4}])
    ['uart_baud_256000__spr_64', 'rpm_297p5__blades_4']

    Too long for a MATLAB name with its suffixes, a name is cut and hashed:

    >>> configuration_names([{"rotor.rpm": 297.5, "observer.gains": "critical"}])
    ['rpm_297p5__9fde2f']
    >>> configuration_names([{}])
    ['scenario']
    """
    names = []
    for values in configurations:
        parts = [f"{KEY_ALIASES.get(k) or _token(str(k)) or 'key'}_{_value_token(v)}" for k, v in values.items()]
        name = "__".join(parts) or NO_VARIED_KEYS
        if not name[0].isalpha():
            name = "c_" + name
        names.append(name if len(name) <= MAX_CONFIGURATION_CHARS else _hashed(name, values))
    counts: dict[str, int] = {}
    for n in names:
        counts[n] = counts.get(n, 0) + 1
    seen: dict[str, int] = {}
    for i, (n, values) in enumerate(zip(names, configurations)):
        if counts[n] > 1:  # equal names (e.g. 300 and 300.0, or the same settings twice)
            k = seen[n] = seen.get(n, 0) + 1
            names[i] = _hashed(n, values, salt=f"/{k}")
    if len(set(names)) != len(names):
        raise ValueError(f"configuration names {names!r}: not unique")
    return names


def _json_value(where: str, x):
    """A setting as JSON types (numpy scalars as Python ones); raises for anything else."""
    if isinstance(x, np.generic):
        x = x.item()
    if x is None or isinstance(x, (bool, int, str)):
        return x
    if isinstance(x, float):
        if not math.isfinite(x):
            raise ValueError(f"{where}={x!r}: must be finite")
        return x
    if isinstance(x, (list, tuple)):
        return [_json_value(f"{where}[{i}]", v) for i, v in enumerate(x)]
    if isinstance(x, dict) and all(isinstance(k, str) for k in x):
        return {k: _json_value(f"{where}[{k!r}]", v) for k, v in x.items()}
    raise ValueError(f"{where}={x!r}: must be a JSON value (bool, number, text, list, table)")


@dataclass(frozen=True, kw_only=True)
class Configuration:
    """One configuration of a table of runs, as :func:`write_exports` writes it.

    Parameters
    ----------
    values : dict
        The settings the table varied, dotted key -> value, in the table's order of keys.
    row : int
        Its position in the delay table (``delay_table.*``), from 0.
    models : dict of str to str, default {}
        Simulation (``"continuous"``, ``"discrete"``) -> the name of its model among the
        exported models; empty when it is excluded.
    excluded : str, default ""
        Empty when the configuration is offered; otherwise one printable line saying why
        no model of it is offered (it overran, it was not fitted).

    Raises
    ------
    ValueError
        Naming the field, its value and what is allowed.
    """

    values: dict
    row: int
    models: dict = field(default_factory=dict)
    excluded: str = ""

    def __post_init__(self):
        if not isinstance(self.values, dict) or not all(isinstance(k, str) and k for k in self.values):
            raise ValueError(f"values={self.values!r}: must be a dict of dotted key -> value")
        object.__setattr__(self, "values", {k: _json_value(f"values[{k!r}]", v) for k, v in self.values.items()})
        if isinstance(self.row, bool) or not isinstance(self.row, (int, np.integer)) or self.row < 0:
            raise ValueError(f"row={self.row!r}: must be an integer >= 0")
        object.__setattr__(self, "row", int(self.row))
        if not isinstance(self.models, dict) or not all(k in SIMULATIONS for k in self.models):
            raise ValueError(f"models={self.models!r}: must map simulations "
                             f"({', '.join(map(repr, SIMULATIONS))}) to model names")
        if not isinstance(self.excluded, str) or not self.excluded.isprintable():
            raise ValueError(f"excluded={self.excluded!r}: must be one line of printable text")
        if bool(self.excluded) == bool(self.models):
            raise ValueError(f"models={self.models!r}, excluded={self.excluded!r}: an offered configuration has "
                             "models and no reason; an excluded one has a reason and no models")

    @property
    def offered(self) -> bool:
        """True when its models are offered (it is not excluded)."""
        return not self.excluded


# --------------------------------------------------------------------------- exports

def _check_models(models: dict, recommended: str) -> None:
    if not isinstance(models, dict) or not models:
        raise ValueError(f"models={models!r}: must be a non-empty dict of name -> EquivalentModel")
    for name, m in models.items():
        if not isinstance(name, str) or not _NAME_RE.fullmatch(name) or keyword.iskeyword(name):
            raise ValueError(f"models key {name!r}: must match [a-z][a-z0-9_]* (at most {MAX_NAME_CHARS} "
                             "characters, not a Python keyword): it names variables in Python and MATLAB")
        if not isinstance(m, EquivalentModel):
            raise ValueError(f"models[{name!r}]={m!r}: must be an EquivalentModel")
        if name in SIMULATIONS and m.simulation != name:
            raise ValueError(f"models[{name!r}].simulation={m.simulation!r}: a model named {name!r} "
                             f"must be for simulation {name!r} (the hold would be counted wrongly)")
    if recommended not in models:
        raise ValueError(f"recommended={recommended!r}: must be one of the models' names "
                         f"{', '.join(map(repr, models))}")


def _check_configurations(configurations: dict, models: dict, rule: str) -> None:
    if not isinstance(configurations, dict) or not configurations:
        raise ValueError(f"configurations={configurations!r}: must be a non-empty dict of name -> Configuration")
    owner: dict[str, str] = {}
    for name, c in configurations.items():
        if not isinstance(name, str) or not _CONFIGURATION_RE.fullmatch(name):
            raise ValueError(f"configurations key {name!r}: must match [a-z][a-z0-9_]* (at most "
                             f"{MAX_CONFIGURATION_CHARS} characters; see configuration_names)")
        if not isinstance(c, Configuration):
            raise ValueError(f"configurations[{name!r}]={c!r}: must be a Configuration")
        for sim, m in c.models.items():
            if m not in models or models[m].simulation != sim or m in owner:
                raise ValueError(f"configurations[{name!r}].models[{sim!r}]={m!r}: must name a model for "
                                 f"simulation {sim!r} of no other configuration")
            owner[m] = name
    if set(owner) != set(models):
        raise ValueError(f"models {sorted(set(models) - set(owner))!r}: belong to no configuration")
    if not isinstance(rule, str) or not rule or not rule.isprintable():
        raise ValueError(f"rule={rule!r}: with configurations, one printable line stating how the recommended "
                         "one was chosen")


def _pade_entries(m: EquivalentModel) -> dict:
    out = {}
    for n in PADE_ORDERS:
        num, den = pade_coefficients(m.tau_s, n)
        err = None if m.check_frequency_hz is None else pade_phase_error_deg(m.tau_s, n, m.check_frequency_hz)
        out[str(n)] = {"num": num, "den": den, "max_phase_error_deg_to_2rev": err}
    return out


def export_data(models: dict[str, EquivalentModel], recommended: str, *,
                configurations: dict[str, Configuration] | None = None, rule: str = "") -> dict:
    """The content of ``equivalent_model.json``, as a dict (see :func:`write_exports`).

    Parameters
    ----------
    models : dict of str to EquivalentModel
        Name -> model; the names rules of :func:`write_exports` apply.
    recommended : str
        The name of the recommended model, one of ``models``.
    configurations : dict of str to Configuration, optional
        The table's configurations, by name (:func:`configuration_names`); every model
        belongs to one. None for the models of a single run.
    rule : str
        With ``configurations``: how the recommended one was chosen (one line).

    Returns
    -------
    dict
        ``format``, ``version``, ``recommended``, ``pade_tolerance_deg`` [deg], a
        ``note``, and ``models``: per name the model's fields plus ``recommended``,
        ``hold``, ``use``, ``exact``, ``check_frequency_hz`` [Hz], ``pade`` (orders of
        :data:`PADE_ORDERS`: ``num``/``den`` in descending powers of s,
        ``max_phase_error_deg_to_2rev`` [deg] or None) and
        ``lowest_pade_order_within_tol_to_2rev``. With ``configurations`` also
        ``recommended_configuration``, ``recommendation_rule``, ``configurations`` (per
        name: ``values``, ``row``, ``offered``, ``excluded`` and ``models``) and, per model,
        ``configuration`` and ``configuration_values``. JSON types only.

    Raises
    ------
    ValueError
        As :func:`write_exports`.
    """
    _check_models(models, recommended)
    owner = {}
    if configurations is not None:
        _check_configurations(configurations, models, rule)
        owner = {m: name for name, c in configurations.items() for m in c.models.values()}
    out = {}
    for name, m in models.items():
        d = asdict(m)
        d["band_hz"] = list(m.band_hz)
        pades = _pade_entries(m)
        within = None
        if m.check_frequency_hz is not None:
            within = next((n for n in PADE_ORDERS
                           if pades[str(n)]["max_phase_error_deg_to_2rev"] <= PADE_TOL_DEG), None)
        d.update({
            "recommended": name == recommended,
            "hold": m.hold,
            "use": _HOLD[m.simulation][1],
            "exact": "K exp(-tau_s s)" + ("" if m.T_s is None else " / (T_s s + 1)"),
            "check_frequency_hz": m.check_frequency_hz,
            "pade": pades,
            "lowest_pade_order_within_tol_to_2rev": within,
        })
        if configurations is not None:
            d["configuration"] = owner[name]
            d["configuration_values"] = dict(configurations[owner[name]].values)
        out[name] = d
    data = {
        "format": "latency_model equivalent model",
        "version": 1,
        "recommended": recommended,
        "pade_tolerance_deg": PADE_TOL_DEG,
        "note": ("python-control has no pure time delay (its open issue #628): exp(-tau_s s) is exact "
                 "in MATLAB ('InputDelay'), Simulink (Transport Delay) or on a frequency grid; GNU Octave's "
                 "control package has no 'InputDelay'. The Pade approximants (num/den in descending powers "
                 "of s, s in rad/s) replace it where a rational model is required, at the phase error given "
                 "up to 2/rev. Use one model: 'continuous' has the hold in tau, 'discrete' does not."),
    }
    if configurations is not None:
        data["recommended_configuration"] = owner[recommended]
        data["recommendation_rule"] = rule
        data["configurations"] = {
            name: {"values": dict(c.values), "row": c.row, "offered": c.offered, "excluded": c.excluded or None,
                   "models": dict(c.models)} for name, c in configurations.items()}
    data["models"] = out
    return data


def _r(x) -> str:
    """A float as a round-trip-exact literal (Python and MATLAB)."""
    return repr(float(x))


def _py_value(x) -> str:
    if x is None:
        return "None"
    if isinstance(x, str):
        return repr(x)
    if isinstance(x, list):
        return "[" + ", ".join(_r(v) for v in x) + "]"
    if isinstance(x, tuple):
        return "(" + ", ".join(_r(v) for v in x) + ("," if len(x) == 1 else "") + ")"
    return _r(x)


def _py_literal(x) -> str:
    """A setting's value (JSON types) as a Python literal; floats round-trip exactly."""
    if x is None or isinstance(x, (bool, str)):
        return repr(x)
    if isinstance(x, int):
        return repr(int(x))
    if isinstance(x, float):
        return _r(x)
    if isinstance(x, list):
        return "[" + ", ".join(map(_py_literal, x)) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{k!r}: {_py_literal(v)}" for k, v in x.items()) + "}"
    raise ValueError(f"{x!r}: not a JSON value")


def _lookup(data: dict) -> dict:
    """``(name, simulation) -> model``: every name ``model(name, simulation=...)`` accepts."""
    models = data["models"]
    table = {(None, None): data["recommended"]}
    for name, m in models.items():
        table[name, None] = table[name, m["simulation"]] = name
    confs = data.get("configurations")
    if confs is None:  # one run: a simulation alone names its model, when only one is for it
        for sim in SIMULATIONS:
            of_sim = [n for n, m in models.items() if m["simulation"] == sim]
            if sim in models or len(of_sim) == 1:
                table[None, sim] = sim if sim in models else of_sim[0]
        return table
    rec = confs[data["recommended_configuration"]]["models"]
    for sim, name in rec.items():
        table[None, sim] = name
        if sim not in models:
            table.setdefault((sim, None), name)
            table.setdefault((sim, sim), name)
    for cname, c in confs.items():
        if not c["offered"]:
            continue
        first = c["models"].get("continuous") or next(iter(c["models"].values()))
        table.setdefault((cname, None), first)
        for sim, name in c["models"].items():
            table.setdefault((cname, sim), name)
            table.setdefault((f"row{c['row']}_{sim}", None), name)
            table.setdefault((f"row{c['row']}_{sim}", sim), name)
    return table


def _python_source(data: dict) -> str:
    rec = data["recommended"]
    names = list(data["models"])
    confs = data.get("configurations")
    L = [
        '"""Equivalent models of the rotor-state estimator, exported by latency_model.',
        "",
        "Generated by latency_model.delay.export.write_exports; do not edit. Needs only numpy and",
        "python-control (import control as ct); no latency_model import.",
        "",
        "Each model is K exp(-tau s) / (T s + 1) (kind 'loes') or K exp(-tau s) (kind 'pure_delay').",
        "python-control has no pure time delay (its open issue #628): the transfer functions",
        "<name>_pade1..3 replace exp(-tau s) by its Pade approximant of that order; the phase error",
        "each costs up to 2/rev is <NAME>_PADE<n>_MAX_PHASE_ERROR_DEG. For margins with the exact",
        "delay, use exact_response() on a frequency grid (e.g. ct.frd(exact_response(name, f), 2*pi*f)).",
        "",
    ]
    if confs is not None:
        L += ["One model per simulation form of each configuration of the table, named",
              "<configuration>_<simulation>; model('<configuration>') is its continuous form,",
              "model('<configuration>', simulation='discrete') the other. CONFIGURATIONS gives every",
              "configuration's settings; EXCLUDED, those offered no model and why.",
              f"Recommended: {data['recommended_configuration']} ({data['recommendation_rule']}).",
              ""]
    L.append("Use ONE model, so that the hold is counted once:")
    for name in names:
        m = data["models"][name]
        tag = " (recommended)" if name == rec else ""
        L.append(f"  {name}{tag}: hold {m['hold']}, {m['use']}.")
    if confs is not None:
        for cname, c in confs.items():
            if not c["offered"]:
                L.append(f"  {cname}: not offered: {c['excluded']}.")
    L += ['"""', "", "import numpy as np", "import control as ct", "",
          f"RECOMMENDED = {rec!r}", f"MODELS = {tuple(names)!r}"]
    if confs is not None:
        L += [f"RECOMMENDED_CONFIGURATION = {data['recommended_configuration']!r}",
              f"RECOMMENDATION_RULE = {data['recommendation_rule']!r}",
              "#: Every configuration of the table, offered or not: the settings it varied (dotted key -> value).",
              "CONFIGURATIONS = {"]
        L += [f"    {cname!r}: {_py_literal(c['values'])}," for cname, c in confs.items()]
        L += ["}", "#: The configurations offered no model, and why.", "EXCLUDED = {"]
        L += [f"    {cname!r}: {c['excluded']!r}," for cname, c in confs.items() if not c["offered"]]
        L += ["}"]
    else:
        L += ["CONFIGURATIONS = {}", "EXCLUDED = {}"]
    L.append("")
    for name in names:
        m, P = data["models"][name], name.upper()
        L += [f"# --- {name}{' (recommended)' if name == rec else ''}: hold {m['hold']}, {m['use']}.",
              f"# Exact model: {m['exact']}. Why: {m['reason'] or '-'}",
              f"# Exact delay elsewhere: MATLAB tf(K, den, 'InputDelay', {P}_TAU_S); Simulink Transport Delay "
              f"block, Time delay = {P}_TAU_S.",
              f"{P}_KIND = {m['kind']!r}",
              f"{P}_SIMULATION = {m['simulation']!r}  # hold {m['hold']}"]
        if "configuration" in m:
            L += [f"{P}_CONFIGURATION = {m['configuration']!r}",
                  f"{P}_VALUES = {_py_literal(m['configuration_values'])}  # the settings of its configuration"]
        L += [f"{P}_TAU_S = {_py_value(m['tau_s'])}  # delay tau [s] of the exact exp(-tau s)",
              f"{P}_SIGMA_S = {_py_value(m['sigma_s'])}  # 1-sigma of tau [s]",
              f"{P}_K = {_py_value(m['K'])}  # gain [-]",
              f"{P}_T_S = {_py_value(m['T_s'])}  # LOES lag T [s] (None: pure delay)",
              f"{P}_BAND_HZ = {_py_value(tuple(m['band_hz']))}  # band where the model holds [Hz]",
              f"{P}_REV_HZ = {_py_value(m['rev_hz'])}  # rotor 1/rev [Hz]",
              f"{P}_REASON = {m['reason']!r}"]
        for n, p in m["pade"].items():
            L += [f"{P}_PADE{n}_NUM = {_py_value(p['num'])}  # Pade order {n} of exp(-tau s), descending powers of s",
                  f"{P}_PADE{n}_DEN = {_py_value(p['den'])}",
                  f"{P}_PADE{n}_MAX_PHASE_ERROR_DEG = {_py_value(p['max_phase_error_deg_to_2rev'])}"
                  "  # up to 2/rev [deg]"]
        den = f"[{P}_T_S, 1.0]" if m["T_s"] is not None else "[1.0]"
        L += ["#: K/(T s + 1) (or K): everything but the delay.",
              f"{name}_rational = ct.tf([{P}_K], {den})"]
        for n in m["pade"]:
            L.append(f"{name}_pade{n} = {name}_rational * ct.tf({P}_PADE{n}_NUM, {P}_PADE{n}_DEN)"
                     f"  # exp(-tau s) as Pade order {n}")
        L.append("")
    L += ["_PADE = {"]
    L += [f"    {name!r}: {{{', '.join(f'{n}: {name}_pade{n}' for n in data['models'][name]['pade'])}}},"
          for name in names]
    L += ["}", "_EXACT = {"]
    L += [f"    {name!r}: ({name.upper()}_K, {name.upper()}_TAU_S, {name.upper()}_T_S)," for name in names]
    L += ["}", "#: (name, simulation) -> model: every name model() and exact_response() accept.", "_LOOKUP = {"]
    L += [f"    {key!r}: {value!r}," for key, value in _lookup(data).items()]
    L += ["}", "", "",
          "def _resolve(name, simulation):",
          "    if name in EXCLUDED:",
          "        raise ValueError(f'name={name!r}: this configuration is offered no model ({EXCLUDED[name]})')",
          "    if (name, simulation) not in _LOOKUP:",
          "        raise ValueError(f'name={name!r}, simulation={simulation!r}: name must be one of MODELS '",
          "                         f'{MODELS}, a configuration of CONFIGURATIONS offered a model, or '",
          "                         f\"'continuous' / 'discrete'; simulation None, 'continuous' or 'discrete'\")",
          "    return _LOOKUP[name, simulation]",
          "", "",
          "def model(name=None, pade_order=3, *, simulation=None):",
          '    """A model as a ct.TransferFunction, exp(-tau s) as a Pade approximant of ``pade_order`` (1, 2 or 3).',
          "",
          "    ``name``: a model's name (MODELS); a configuration's (CONFIGURATIONS), whose model for",
          "    ``simulation`` it gives (default 'continuous'); 'continuous' or 'discrete' (that form of",
          "    the recommended configuration); None (RECOMMENDED, or its ``simulation`` form). The hold",
          '    is in the "continuous" form, not in the "discrete" one."""',
          "    key = _resolve(name, simulation)",
          "    if pade_order not in _PADE[key]:",
          "        raise ValueError(f'pade_order={pade_order!r}: must be one of {tuple(_PADE[key])}')",
          "    return _PADE[key][pade_order]",
          "", "",
          "def exact_response(name, f_hz, *, simulation=None):",
          '    """Exact frequency response K exp(-j w tau) / (j w T + 1) of a model at ``f_hz`` [Hz] (names as model())."""',
          "    K, tau, T = _EXACT[_resolve(name, simulation)]",
          "    w = 2 * np.pi * np.asarray(f_hz, dtype=float)",
          "    lag = 1.0 if T is None else 1j * w * T + 1.0",
          "    return K * np.exp(-1j * w * tau) / lag",
          ""]
    return "\n".join(L)


def _m_value(x) -> str:
    if x is None:
        return "[]"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_r(v) for v in x) + "]"
    return _r(x)


def _m_str(s: str) -> str:
    return "'" + s.replace("'", "''") + "'"


def _m_setting(x) -> str:
    """A setting's value in MATLAB: a number, true/false, a char array, a row of numbers, or JSON text."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, (int, float)):
        return repr(int(x)) if isinstance(x, int) else _r(x)
    if isinstance(x, str):
        return _m_str(x)
    if isinstance(x, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x):
        return "[" + ", ".join(repr(v) if isinstance(v, int) else _r(v) for v in x) + "]"
    return _m_str(json.dumps(x, sort_keys=True))


def _m_settings(values: dict) -> str:
    """Settings as an n-by-2 cell {key, value; ...} (``cell(0, 2)`` when none)."""
    if not values:
        return "cell(0, 2)"
    return "{" + "; ".join(f"{_m_str(k)}, {_m_setting(v)}" for k, v in values.items()) + "}"


def _matlab_source(data: dict) -> str:
    rec = data["recommended"]
    confs = data.get("configurations")
    L = [
        "% equivalent_model.m -- equivalent models of the rotor-state estimator, exported by latency_model.",
        "% Generated by latency_model.delay.export.write_exports; do not edit. Run it as a script, in MATLAB",
        "% (Control System Toolbox) or in GNU Octave with its control package. It defines, for each model",
        "% <name>, the numbers (<name>_tau_s, _K, ...), the Pade approximants <name>_padeN_num / _den",
        "% (N = 1..3) with their transfer functions <name>_padeN_sys, <name>_transport_delay_s for a",
        "% Simulink Transport Delay block and, in MATLAB only, <name>_sys with the exact delay ('InputDelay',",
        "% which GNU Octave's tf does not have).",
        "% Each model is K exp(-tau s)/(T s + 1) ('loes') or K exp(-tau s) ('pure_delay').",
        "% Use ONE model, so that the hold is counted once:",
    ]
    for name, m in data["models"].items():
        L.append(f"%   {name}{' (recommended)' if name == rec else ''}: hold {m['hold']}, {m['use']}.")
    L += ["", f"equivalent_model_recommended = {_m_str(rec)};"]
    if confs is not None:
        excluded = [(n, c) for n, c in confs.items() if not c["offered"]]
        L += [f"equivalent_model_recommended_configuration = {_m_str(data['recommended_configuration'])};",
              f"equivalent_model_rule = {_m_str(data['recommendation_rule'])};",
              "% Configurations offered no model, and why: {name, reason; ...}",
              "equivalent_model_excluded = " + ("{" + "; ".join(f"{_m_str(n)}, {_m_str(c['excluded'])}"
                                                                for n, c in excluded) + "};"
                                                if excluded else "cell(0, 2);")]
        for n, c in excluded:
            L.append(f"%   {n}: " + ", ".join(f"{k} = {v}" for k, v in c["values"].items()) + f": {c['excluded']}")
    L.append("")
    for name, m in data["models"].items():
        L += [f"%% {name}{' (recommended)' if name == rec else ''}: hold {m['hold']}",
              f"% {m['use']}.",
              f"% Why: {m['reason'] or '-'}",
              f"{name}_kind = {_m_str(m['kind'])};",
              f"{name}_simulation = {_m_str(m['simulation'])};"]
        if "configuration" in m:
            L += [f"{name}_configuration = {_m_str(m['configuration'])};",
                  f"{name}_values = {_m_settings(m['configuration_values'])};  % its settings: {{key, value; ...}}"]
        L += [f"{name}_reason = {_m_str(m['reason'])};",
              f"{name}_tau_s = {_m_value(m['tau_s'])};  % delay tau [s]",
              f"{name}_sigma_s = {_m_value(m['sigma_s'])};  % 1-sigma of tau [s] ([] = unknown)",
              f"{name}_K = {_m_value(m['K'])};  % gain [-]",
              f"{name}_T_s = {_m_value(m['T_s'])};  % LOES lag T [s] ([] = pure delay, no lag)",
              f"{name}_band_hz = {_m_value(m['band_hz'])};  % band where the model holds [Hz]",
              f"{name}_rev_hz = {_m_value(m['rev_hz'])};  % rotor 1/rev [Hz] ([] = unknown)",
              "% Simulink: a Transport Delay block with 'Time delay' = this value [s]"
              + (f", in series with a Transfer Fcn block K/(T s + 1) (Numerator {name}_K, "
                 f"Denominator [{name}_T_s 1])" if m["T_s"] is not None else f", in series with a Gain block {name}_K")
              + ":",
              f"{name}_transport_delay_s = {name}_tau_s;"]
        for n, p in m["pade"].items():
            L += [f"% Pade order {n} of exp(-tau s) (descending powers of s), where a rational model is "
                  f"required; phase error up to 2/rev [deg] below:",
                  f"{name}_pade{n}_num = {_m_value(p['num'])};",
                  f"{name}_pade{n}_den = {_m_value(p['den'])};",
                  f"{name}_pade{n}_max_phase_error_deg = {_m_value(p['max_phase_error_deg_to_2rev'])};"]
        L.append("")
    # Every number above is plain arithmetic, defined whatever toolbox there is; the objects
    # below need tf (and the exact delay MATLAB's 'InputDelay', which Octave's tf refuses).
    L += ["%% Transfer functions: the Control System Toolbox (MATLAB) or the control package (GNU Octave)",
          "if exist('OCTAVE_VERSION', 'builtin') ~= 0",
          "  pkg('load', 'control');  % GNU Octave: tf is in the control package (Debian: octave-control)",
          "end"]
    for name, m in data["models"].items():
        for n in m["pade"]:
            L.append(f"{name}_pade{n}_sys = tf({name}_K, [{name}_T_s 1]) * tf({name}_pade{n}_num, {name}_pade{n}_den);"
                     if m["T_s"] is not None else
                     f"{name}_pade{n}_sys = {name}_K * tf({name}_pade{n}_num, {name}_pade{n}_den);")
    L += ["% The exact delay (MATLAB only: GNU Octave's tf has no 'InputDelay'; use the Pade models there):",
          "if exist('OCTAVE_VERSION', 'builtin') == 0"]
    for name, m in data["models"].items():
        L.append(f"  {name}_sys = tf({name}_K, [{name}_T_s 1], 'InputDelay', {name}_tau_s);" if m["T_s"] is not None
                 else f"  {name}_sys = tf({name}_K, 1, 'InputDelay', {name}_tau_s);")
    L += ["end", ""]
    return "\n".join(L)


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` without following a symlink planted there
    (:func:`latency_model.fileio.atomic_open`: a temporary file, then ``os.replace``)."""

    with atomic_open(path, "w", newline="\n") as f:
        f.write(text)


def write_exports(models: dict[str, EquivalentModel], out_dir, *, recommended: str,
                  configurations: dict[str, Configuration] | None = None, rule: str = "") -> list[Path]:
    """Write the equivalent models for a control designer's simulation.

    Parameters
    ----------
    models : dict of str to EquivalentModel
        Name -> model, e.g. ``{"continuous": ..., "discrete": ...}``. Names match
        ``[a-z][a-z0-9_]*``, at most :data:`MAX_NAME_CHARS` (37) characters (they name
        Python and MATLAB variables); a model named ``"continuous"`` or ``"discrete"``
        must have that ``simulation``.
    out_dir : str or path-like
        Directory, created if missing.
    recommended : str
        The name of the recommended model.
    configurations : dict of str to Configuration, optional
        For a table of runs: its configurations by name (:func:`configuration_names`), the
        excluded ones with their reason; every model belongs to one offered configuration.
        None for a single run.
    rule : str
        With ``configurations``: one line stating how the recommended one was chosen; it is
        written into every file.

    Returns
    -------
    list of pathlib.Path
        ``equivalent_model.json``, ``equivalent_model.py`` and ``equivalent_model.m`` in ``out_dir``:

        - JSON: every model's fields, whether it is recommended, its hold, Padé num/den of
          orders 1–3 with their largest phase error up to 2/rev [deg] (null without
          ``rev_hz``); with configurations, each one's settings, whether it is offered and why
          not, and the rule;
        - Python: constants ``<NAME>_TAU_S`` ..., ``<NAME>_PADE<n>_NUM/_DEN``, transfer
          functions ``<name>_pade<n>`` (python-control), ``CONFIGURATIONS``, ``EXCLUDED``,
          ``model(name, pade_order=3, *, simulation=None)`` (a model's or a configuration's
          name) and ``exact_response(name, f_hz)``; imports only numpy and python-control;
        - MATLAB / GNU Octave: the numbers, Padé ``<name>_pade<n>_num/_den`` and
          ``<name>_pade<n>_sys``, ``<name>_transport_delay_s`` for a Simulink Transport Delay
          block, and in MATLAB only ``<name>_sys = tf(K, [T 1], 'InputDelay', tau)`` (the
          exact delay; Octave's ``tf`` has no ``'InputDelay'``).

        Floats are written with ``repr``: the three files hold the same numbers exactly.

    Raises
    ------
    ValueError
        A bad name, a model that is not an :class:`EquivalentModel`, a name/simulation
        mismatch, ``recommended`` not among the names, a model of no configuration or of
        two, or configurations without a rule.

    Notes
    -----
    All three texts are built before anything is written. Each file is written to a
    temporary file in ``out_dir`` and moved into place with ``os.replace``, so a
    pre-existing symlink at a target path is replaced, never followed.
    """
    data = export_data(models, recommended, configurations=configurations, rule=rule)
    texts = (json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n",
             _python_source(data), _matlab_source(data))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fname, text in zip(EXPORT_FILES, texts):
        p = out / fname
        _write_atomic(p, text)
        paths.append(p)
    return paths
