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
replaces ``e^{−τs}`` by a Padé approximant (:func:`pade`) whose phase error up to 2/rev is
given by :func:`pade_phase_error_deg`. :func:`write_exports` writes every model as JSON, as
an importable Python module (python-control and numpy only) and as a MATLAB script (with
the exact ``'InputDelay'`` and the Simulink *Transport Delay* value). Every float is
written with ``repr``, so the three files hold the same numbers exactly.

python-control is imported inside the functions that need it, not with this module.
"""

from __future__ import annotations

import json
import keyword
import math
import re
from dataclasses import asdict, dataclass
from numbers import Real
from pathlib import Path

import numpy as np
from latency_model.fileio import atomic_open

from latency_model.delay.pade import PADE_TOL_DEG

#: The allowed values of :attr:`EquivalentModel.kind`.
KINDS = ("pure_delay", "loes")
#: The allowed values of :attr:`EquivalentModel.simulation`.
SIMULATIONS = ("continuous", "discrete")
#: The Padé orders that are exported [-].
PADE_ORDERS = (1, 2, 3)
#: Points of the frequency grid on which the phase error is maximised [-].
PHASE_GRID_POINTS = 1001
#: The files :func:`write_exports` writes, in the order it returns them.
EXPORT_FILES = ("equivalent_model.json", "equivalent_model.py", "equivalent_model.m")

_NAME_RE = re.compile(r"[a-z][a-z0-9_]{0,30}")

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


def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order={order!r}: must be an integer >= 1")
    return int(order)


def pade(tau_s: float, order: int) -> tuple[list[float], list[float]]:
    """Padé approximant of ``e^{−τs}`` (python-control ``control.pade``).

    Parameters
    ----------
    tau_s : float
        Delay τ [s], finite, >= 0.
    order : int
        Order n >= 1 of numerator and denominator [-].

    Returns
    -------
    num, den : list of float
        Coefficients in descending powers of s (s in rad/s), denominator monic.

    Raises
    ------
    ValueError
        For a negative or non-finite delay, or an order below 1.

    Examples
    --------
    >>> num, den = pade(0.002, 1)
    >>> num, den
    ([-1.0, 1000.0], [1.0, 1000.0])
    >>> pade(0.0, 2)
    ([1.0], [1.0])
    """
    import control

    tau = _finite("tau_s", tau_s)
    if tau < 0:
        raise ValueError(f"tau_s={tau_s!r}: must be >= 0 s")
    num, den = control.pade(tau, _check_order(order))
    return [float(c) for c in num], [float(c) for c in den]


def _continuous_phase_rad(coeffs, w) -> np.ndarray:
    """Phase of the polynomial at jω, continuous in ω, up to a constant [rad]."""
    out = np.zeros_like(w)
    for r in np.roots(coeffs):
        # arg(jω − r) = arctan((ω − Im r) / (−Re r)) + a constant (Re r ≠ 0 for a Padé root)
        out += np.arctan((w - r.imag) / -r.real)
    return out


def pade_phase_error_deg(tau_s: float, order: int, f_max_hz: float) -> float:
    """Largest phase error of the Padé approximant of ``e^{−τs}`` up to ``f_max_hz`` [deg].

    The approximant is all-pass (no magnitude error); its phase is computed from its
    roots, continuous in frequency (no wrapping at any delay), and compared with
    the exact ``−ωτ`` on ``PHASE_GRID_POINTS`` frequencies from 0 to ``f_max_hz``.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], finite, >= 0.
    order : int
        Padé order [-], >= 1.
    f_max_hz : float
        Upper end of the band [Hz], finite, >= 0 (2/rev for the exports).

    Returns
    -------
    float
        ``max |∠P(j2πf) + 2πfτ|`` over ``0 <= f <= f_max_hz`` [deg], >= 0.
    """
    f_max = _finite("f_max_hz", f_max_hz)
    if f_max < 0:
        raise ValueError(f"f_max_hz={f_max_hz!r}: must be >= 0 Hz")
    num, den = pade(tau_s, order)
    w = np.linspace(0.0, 2 * np.pi * f_max, PHASE_GRID_POINTS)
    phase = _continuous_phase_rad(num, w) - _continuous_phase_rad(den, w)
    err = phase - phase[0] + w * float(tau_s)  # P(0) = 1: zero phase at ω = 0
    return float(np.degrees(np.max(np.abs(err))))


def lowest_pade_order(tau_s: float, f_max_hz: float, tol_deg: float = PADE_TOL_DEG,
                      orders=PADE_ORDERS) -> int | None:
    """Lowest Padé order whose phase error up to ``f_max_hz`` is within ``tol_deg``.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], finite, >= 0.
    f_max_hz : float
        Upper end of the band [Hz], finite, >= 0 (2/rev for the exports).
    tol_deg : float
        Largest phase error accepted [deg]; default :data:`PADE_TOL_DEG` (1°).
    orders : iterable of int
        Orders tried, in this order, each >= 1 [-]; default :data:`PADE_ORDERS`.

    Returns
    -------
    int or None
        The first of ``orders`` with :func:`pade_phase_error_deg` <= ``tol_deg``; None
        when none is.

    Examples
    --------
    A 4.5 ms delay up to 10 Hz (2/rev at 300 rpm) needs order 1; 50 ms needs more than 3:

    >>> lowest_pade_order(4.5e-3, 10.0), lowest_pade_order(0.05, 10.0)
    (1, None)
    """
    for n in orders:
        if pade_phase_error_deg(tau_s, n, f_max_hz) <= tol_deg:
            return n
    return None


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
        Order of the Padé approximant of ``e^{−τs}`` [-]. None: the lowest order in
        ``PADE_ORDERS`` whose phase error up to 2/rev is <= ``PADE_TOL_DEG`` (1°), or 3 if
        none is; this needs ``model.rev_hz``.

    Returns
    -------
    control.TransferFunction
        Continuous time, s in rad/s.

    Raises
    ------
    ValueError
        ``pade_order`` None with ``model.rev_hz`` None, or an order below 1.
    """
    import control

    if pade_order is None:
        if model.check_frequency_hz is None:
            raise ValueError("pade_order=None needs model.rev_hz (to check the phase error to 2/rev); "
                             "give rev_hz or an integer pade_order >= 1")
        pade_order = lowest_pade_order(model.tau_s, model.check_frequency_hz) or PADE_ORDERS[-1]
    num, den = pade(model.tau_s, pade_order)
    rnum, rden = _rational(model)
    return control.tf(rnum, rden) * control.tf(num, den)


# --------------------------------------------------------------------------- exports

def _check_models(models: dict, recommended: str) -> None:
    if not isinstance(models, dict) or not models:
        raise ValueError(f"models={models!r}: must be a non-empty dict of name -> EquivalentModel")
    for name, m in models.items():
        if not isinstance(name, str) or not _NAME_RE.fullmatch(name) or keyword.iskeyword(name):
            raise ValueError(f"models key {name!r}: must match [a-z][a-z0-9_]* (at most 31 characters, "
                             "not a Python keyword): it names variables in Python and MATLAB")
        if not isinstance(m, EquivalentModel):
            raise ValueError(f"models[{name!r}]={m!r}: must be an EquivalentModel")
        if name in SIMULATIONS and m.simulation != name:
            raise ValueError(f"models[{name!r}].simulation={m.simulation!r}: a model named {name!r} "
                             f"must be for simulation {name!r} (the hold would be counted wrongly)")
    if recommended not in models:
        raise ValueError(f"recommended={recommended!r}: must be one of the models' names "
                         f"{', '.join(map(repr, models))}")


def _pade_entries(m: EquivalentModel) -> dict:
    out = {}
    for n in PADE_ORDERS:
        num, den = pade(m.tau_s, n)
        err = None if m.check_frequency_hz is None else pade_phase_error_deg(m.tau_s, n, m.check_frequency_hz)
        out[str(n)] = {"num": num, "den": den, "max_phase_error_deg_to_2rev": err}
    return out


def export_data(models: dict[str, EquivalentModel], recommended: str) -> dict:
    """The content of ``equivalent_model.json``, as a dict (see :func:`write_exports`).

    Parameters
    ----------
    models : dict of str to EquivalentModel
        Name -> model; the names rules of :func:`write_exports` apply.
    recommended : str
        The name of the recommended model, one of ``models``.

    Returns
    -------
    dict
        ``format``, ``version``, ``recommended``, ``pade_tolerance_deg`` [deg], a
        ``note``, and ``models``: per name the model's fields plus ``recommended``,
        ``hold``, ``use``, ``exact``, ``check_frequency_hz`` [Hz], ``pade`` (orders of
        :data:`PADE_ORDERS`: ``num``/``den`` in descending powers of s,
        ``max_phase_error_deg_to_2rev`` [deg] or None) and
        ``lowest_pade_order_within_tol_to_2rev``. JSON types only.

    Raises
    ------
    ValueError
        As :func:`write_exports`.
    """
    _check_models(models, recommended)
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
        out[name] = d
    return {
        "format": "latency_model equivalent model",
        "version": 1,
        "recommended": recommended,
        "pade_tolerance_deg": PADE_TOL_DEG,
        "note": ("python-control has no pure time delay (its open issue #628): exp(-tau_s s) is exact "
                 "in MATLAB ('InputDelay'), Simulink (Transport Delay) or on a frequency grid; the Pade "
                 "approximants (num/den in descending powers of s, s in rad/s) replace it where a "
                 "rational model is required, at the phase error given up to 2/rev. Use one model: "
                 "'continuous' has the hold in tau, 'discrete' does not."),
        "models": out,
    }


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


def _python_source(data: dict) -> str:
    rec = data["recommended"]
    names = list(data["models"])
    default = "continuous" if "continuous" in names else rec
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
        "Use ONE model, so that the hold is counted once:",
    ]
    for name in names:
        m = data["models"][name]
        tag = " (recommended)" if name == rec else ""
        L.append(f"  {name}{tag}: hold {m['hold']}, {m['use']}.")
    L += ['"""', "", "import numpy as np", "import control as ct", "",
          f"RECOMMENDED = {rec!r}", f"MODELS = {tuple(names)!r}", ""]
    for name in names:
        m, P = data["models"][name], name.upper()
        L += [f"# --- {name}{' (recommended)' if name == rec else ''}: hold {m['hold']}, {m['use']}.",
              f"# Exact model: {m['exact']}. Why: {m['reason'] or '-'}",
              f"# Exact delay elsewhere: MATLAB tf(K, den, 'InputDelay', {P}_TAU_S); Simulink Transport Delay "
              f"block, Time delay = {P}_TAU_S.",
              f"{P}_KIND = {m['kind']!r}",
              f"{P}_SIMULATION = {m['simulation']!r}  # hold {m['hold']}",
              f"{P}_TAU_S = {_py_value(m['tau_s'])}  # delay tau [s] of the exact exp(-tau s)",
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
    L += ["}", "", "",
          f"def model(name={default!r}, pade_order=3):",
          '    """The model ``name`` as a ct.TransferFunction, exp(-tau s) as a Pade approximant of',
          '    ``pade_order`` (1, 2 or 3). Names: MODELS; the hold is in "continuous", not in "discrete"."""',
          "    if name not in _PADE:",
          "        raise ValueError(f'name={name!r}: must be one of {MODELS}')",
          "    if pade_order not in _PADE[name]:",
          "        raise ValueError(f'pade_order={pade_order!r}: must be one of {tuple(_PADE[name])}')",
          "    return _PADE[name][pade_order]",
          "", "",
          "def exact_response(name, f_hz):",
          '    """Exact frequency response K exp(-j w tau) / (j w T + 1) of model ``name`` at ``f_hz`` [Hz]."""',
          "    if name not in _EXACT:",
          "        raise ValueError(f'name={name!r}: must be one of {MODELS}')",
          "    K, tau, T = _EXACT[name]",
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


def _matlab_source(data: dict) -> str:
    rec = data["recommended"]
    L = [
        "% equivalent_model.m -- equivalent models of the rotor-state estimator, exported by latency_model.",
        "% Generated by latency_model.delay.export.write_exports; do not edit. Run it as a script:",
        "% it defines, for each model <name>, <name>_sys (exact delay, 'InputDelay'), the Pade",
        "% approximants <name>_padeN_num / _den (N = 1..3) and <name>_transport_delay_s.",
        "% Each model is K exp(-tau s)/(T s + 1) ('loes') or K exp(-tau s) ('pure_delay').",
        "% Use ONE model, so that the hold is counted once:",
    ]
    for name, m in data["models"].items():
        L.append(f"%   {name}{' (recommended)' if name == rec else ''}: hold {m['hold']}, {m['use']}.")
    L += ["", f"equivalent_model_recommended = {_m_str(rec)};", ""]
    for name, m in data["models"].items():
        lag = m["T_s"] is not None
        L += [f"%% {name}{' (recommended)' if name == rec else ''}: hold {m['hold']}",
              f"% {m['use']}.",
              f"% Why: {m['reason'] or '-'}",
              f"{name}_kind = {_m_str(m['kind'])};",
              f"{name}_simulation = {_m_str(m['simulation'])};",
              f"{name}_reason = {_m_str(m['reason'])};",
              f"{name}_tau_s = {_m_value(m['tau_s'])};  % delay tau [s]",
              f"{name}_sigma_s = {_m_value(m['sigma_s'])};  % 1-sigma of tau [s] ([] = unknown)",
              f"{name}_K = {_m_value(m['K'])};  % gain [-]",
              f"{name}_T_s = {_m_value(m['T_s'])};  % LOES lag T [s] ([] = pure delay, no lag)",
              f"{name}_band_hz = {_m_value(m['band_hz'])};  % band where the model holds [Hz]",
              f"{name}_rev_hz = {_m_value(m['rev_hz'])};  % rotor 1/rev [Hz] ([] = unknown)",
              "% The model with the exact delay (Control System Toolbox):",
              (f"{name}_sys = tf({name}_K, [{name}_T_s 1], 'InputDelay', {name}_tau_s);" if lag else
               f"{name}_sys = tf({name}_K, 1, 'InputDelay', {name}_tau_s);"),
              "% Simulink: a Transport Delay block with 'Time delay' = this value [s]"
              + (f", in series with a Transfer Fcn block K/(T s + 1) (Numerator {name}_K, "
                 f"Denominator [{name}_T_s 1])" if lag else f", in series with a Gain block {name}_K") + ":",
              f"{name}_transport_delay_s = {name}_tau_s;"]
        for n, p in m["pade"].items():
            L += [f"% Pade order {n} of exp(-tau s) (descending powers of s), where a rational model is "
                  f"required; phase error up to 2/rev [deg] below:",
                  f"{name}_pade{n}_num = {_m_value(p['num'])};",
                  f"{name}_pade{n}_den = {_m_value(p['den'])};",
                  f"{name}_pade{n}_max_phase_error_deg = {_m_value(p['max_phase_error_deg_to_2rev'])};",
                  (f"{name}_pade{n}_sys = tf({name}_K, [{name}_T_s 1]) * tf({name}_pade{n}_num, "
                   f"{name}_pade{n}_den);" if lag else
                   f"{name}_pade{n}_sys = {name}_K * tf({name}_pade{n}_num, {name}_pade{n}_den);")]
        L.append("")
    return "\n".join(L)


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` without following a symlink planted there
    (:func:`latency_model.fileio.atomic_open`: a temporary file, then ``os.replace``)."""

    with atomic_open(path, "w", newline="\n") as f:
        f.write(text)


def write_exports(models: dict[str, EquivalentModel], out_dir, *, recommended: str) -> list[Path]:
    """Write the equivalent models for a control designer's simulation.

    Parameters
    ----------
    models : dict of str to EquivalentModel
        Name -> model, e.g. ``{"continuous": ..., "discrete": ...}``. Names match
        ``[a-z][a-z0-9_]*`` (they name Python and MATLAB variables); a model named
        ``"continuous"`` or ``"discrete"`` must have that ``simulation``.
    out_dir : str or path-like
        Directory, created if missing.
    recommended : str
        The name of the recommended model.

    Returns
    -------
    list of pathlib.Path
        ``equivalent_model.json``, ``equivalent_model.py`` and ``equivalent_model.m`` in ``out_dir``:

        - JSON: every model's fields, whether it is recommended, its hold, Padé num/den of
          orders 1–3 with their largest phase error up to 2/rev [deg] (null without ``rev_hz``);
        - Python: constants ``<NAME>_TAU_S`` ..., ``<NAME>_PADE<n>_NUM/_DEN``, transfer
          functions ``<name>_pade<n>`` (python-control), ``model(name, pade_order=3)`` and
          ``exact_response(name, f_hz)``; imports only numpy and python-control;
        - MATLAB: ``<name>_sys = tf(K, [T 1], 'InputDelay', tau)`` (exact delay), Padé
          ``<name>_pade<n>_num/_den``, and ``<name>_transport_delay_s`` for a Simulink
          Transport Delay block.

        Floats are written with ``repr``: the three files hold the same numbers exactly.

    Raises
    ------
    ValueError
        A bad name, a model that is not an :class:`EquivalentModel`, a name/simulation
        mismatch, or ``recommended`` not among the names.

    Notes
    -----
    All three texts are built before anything is written. Each file is written to a
    temporary file in ``out_dir`` and moved into place with ``os.replace``, so a
    pre-existing symlink at a target path is replaced, never followed.
    """
    data = export_data(models, recommended)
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
