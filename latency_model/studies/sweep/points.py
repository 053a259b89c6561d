"""Point sets of a sweep, each point's identity and seed, and the sweep file.

A *point* is a set of dotted scenario overrides (``{"uart.baud": 256000,
"clock.samples_per_rev": 64}``). Point sets:

* :func:`grid`: every combination (Cartesian product; the first key varies slowest);
* :func:`zipped`: lists of one length taken together, element by element;
* :func:`sampled`: ``n`` random (``"random"``) or Latin-hypercube (``"lhs"``,
  :class:`scipy.stats.qmc.LatinHypercube`) samples of ranges or lists, for tolerance
  studies; reproducible from the sweep's seed.

Blocks given together combine as a product (:func:`combine`): a grid of bauds × 100
tolerance samples is 100 points per baud.

**Identity.** :func:`point_id` is a hash (SHA-256, 16 hex digits) of the base scenario
mapping and the point's overrides (seed included), as canonical JSON: the same point of
the same sweep has the same id wherever and whenever it runs, which is what lets an
interrupted sweep resume without redoing a finished point.

**Seeds.** With ``seeds = "derived"`` (the sweep's default) each point gets its own
seed, :func:`derived_seed`: the first 8 bytes of SHA-256 of
``"latency_model.studies.sweep.seed/1"``, the sweep's seed and the point's canonical JSON,
as a big-endian integer shifted right by one bit (0 <= seed < 2**63). It depends on the
point's values only, not on its position or on where it ran, so adding points to a sweep
leaves the others' seeds alone. ``seeds = "scenario"`` gives every point the scenario's
own seed (common random numbers: differences between points are the configuration's,
not the noise's); the delay table does that. A point that varies ``seed`` itself keeps
its value.
"""

from __future__ import annotations

import abc
import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np

from latency_model.errors import ScenarioError
from latency_model.fileio import read_text_bounded
from latency_model.scenario import _toml_loads

#: What ``seeds`` may be.
SEED_POLICIES = ("derived", "scenario")
#: Point-sampling methods.
SAMPLE_METHODS = ("random", "lhs")
#: Most points a sweep may have.
MAX_POINTS = 1_000_000


def canonical(obj) -> str:
    """Canonical JSON (sorted keys, no spaces; floats as Python's shortest repr)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=True)


def point_id(base: dict, overrides: dict) -> str:
    """The hash that names a point: the base mapping and the point's overrides [16 hex digits]."""
    text = canonical({"format": 1, "base": base, "point": overrides})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def derived_seed(sweep_seed: int, overrides: dict) -> int:
    """A point's own seed from the sweep's seed and the point's values (see the module docstring).

    >>> derived_seed(1, {"uart.baud": 256000}) == derived_seed(1, {"uart.baud": 256000})
    True
    >>> 0 <= derived_seed(1, {"uart.baud": 256000}) < 2**63
    True
    """
    text = f"latency_model.studies.sweep.seed/1\0{int(sweep_seed)}\0{canonical(overrides)}"
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1


def grid_size(vary: dict[str, list]) -> int:
    """How many points :func:`grid` has, without building them.

    >>> grid_size({"a": [1, 2], "b": [3, 4, 5]})
    6
    """
    return math.prod(len(v) for v in vary.values())


def iter_grid(vary: dict[str, list]):
    """The points of :func:`grid` one at a time (the grid is never held whole).

    >>> next(iter_grid({"a": [1, 2], "b": [3, 4]}))
    {'a': 1, 'b': 3}
    """
    keys = list(vary)
    return (dict(zip(keys, combo)) for combo in itertools.product(*(vary[k] for k in keys)))


def grid(vary: dict[str, list], where: str = "grid") -> list[dict]:
    """Every combination of the varied values (the first key varies slowest); more than
    :data:`MAX_POINTS` is refused before any point is built.

    >>> grid({"a": [1, 2], "b": [3, 4]})
    [{'a': 1, 'b': 3}, {'a': 1, 'b': 4}, {'a': 2, 'b': 3}, {'a': 2, 'b': 4}]
    """
    n = grid_size(vary)
    if n > MAX_POINTS:
        raise ScenarioError([f"{where}: {n:,} points ({' x '.join(str(len(v)) for v in vary.values())}), more "
                             f"than {MAX_POINTS:,}"])
    return list(iter_grid(vary))


def zipped(lists: dict[str, list], where: str = "zip") -> list[dict]:
    """The lists taken together, element by element (all of one length).

    >>> zipped({"a": [1, 2], "b": [3, 4]})
    [{'a': 1, 'b': 3}, {'a': 2, 'b': 4}]
    """
    lengths = {k: len(v) for k, v in lists.items()}
    if len(set(lengths.values())) > 1:
        raise ScenarioError([f"{where}: the lists must have one length, got "
                             + ", ".join(f"{k} {n}" for k, n in lengths.items())])
    keys = list(lists)
    return [dict(zip(keys, vals)) for vals in zip(*(lists[k] for k in keys))]


def sampled(ranges: dict[str, dict], n: int, method: str = "lhs", seed: int = 0, where: str = "sample") -> list[dict]:
    """``n`` samples of the ranges, random or Latin-hypercube, reproducible from ``seed``.

    Each key's entry is a range ``{low, high}`` with ``dist`` ``"uniform"`` (default),
    ``"loguniform"`` or ``"integer"`` (``low`` to ``high`` inclusive), or a list to choose
    from, ``{values = [...]}`` (each equally likely).

    >>> pts = sampled({"rotor.rpm": {"low": 280, "high": 320}}, 4, "lhs", seed=1)
    >>> len(pts), all(280 <= p["rotor.rpm"] <= 320 for p in pts)
    (4, True)
    >>> sorted(int((p["rotor.rpm"] - 280) // 10) for p in pts)   # one sample in each quarter
    [0, 1, 2, 3]
    """
    keys, cols = _sample_columns(ranges, n, method, seed, where)
    return [{k: col[i] for k, col in zip(keys, cols)} for i in range(n)]


def _sample_columns(ranges: dict[str, dict], n: int, method: str, seed: int, where: str) -> tuple[tuple, list]:
    """The keys and one list of values per key of :func:`sampled`."""
    if method not in SAMPLE_METHODS:
        raise ScenarioError([f"{where}.method = {method!r}: allowed {', '.join(map(repr, SAMPLE_METHODS))}"])
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_POINTS:
        raise ScenarioError([f"{where}.n = {n!r}: a whole number of samples from 1 to {MAX_POINTS:,}"])
    keys = list(ranges)
    if not keys:
        raise ScenarioError([f"{where}.keys: give at least one key to sample"])
    rng = np.random.default_rng(seed)
    if method == "lhs":
        u = latin_hypercube(n, len(keys), rng)
    else:
        u = rng.random((n, len(keys)))
    cols = [_transform(k, ranges[k], u[:, j], f"{where}.keys.{k}") for j, k in enumerate(keys)]
    return tuple(keys), cols


def latin_hypercube(n: int, d: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` Latin-hypercube samples in ``[0, 1)^d``: one in each of ``n`` equal slices of
    every axis, at a uniform place in its slice.

    The samples of ``scipy.stats.qmc.LatinHypercube(d=d, rng=rng).random(n)`` (scrambled,
    strength 1, not optimised: SciPy's ``_random_lhs``), the same draws in the same order,
    without importing ``scipy.stats`` (about a second of a sweep's start).

    Parameters
    ----------
    n, d : int
        Samples and dimensions [-].
    rng : numpy.random.Generator
        As SciPy's engine, the draws are from a child of it (``rng.spawn(1)[0]``): ``n * d``
        uniforms, then one shuffle per dimension.

    Returns
    -------
    numpy.ndarray
        Shape ``(n, d)`` [-].

    Examples
    --------
    >>> u = latin_hypercube(4, 2, np.random.default_rng(1))
    >>> sorted((u * 4).astype(int)[:, 0].tolist()), sorted((u * 4).astype(int)[:, 1].tolist())
    ([0, 1, 2, 3], [0, 1, 2, 3])
    """
    rng = rng.spawn(1)[0]
    u = rng.uniform(size=(n, d))
    perms = np.tile(np.arange(1, n + 1), (d, 1))
    for i in range(d):
        rng.shuffle(perms[i, :])
    return (perms.T - u) / n


def _transform(key: str, spec, u: np.ndarray, where: str) -> list:
    """Uniform [0, 1) samples to a key's values."""
    if not isinstance(spec, dict):
        raise ScenarioError([f"{where} = {spec!r}: give a range {{low = ..., high = ...}} or {{values = [...]}}"])
    unknown = set(spec) - {"low", "high", "dist", "values"}
    if unknown:
        raise ScenarioError([f"{where}: unknown {', '.join(sorted(unknown))} (allowed low, high, dist, values)"])
    if "values" in spec:
        vals = spec["values"]
        if not isinstance(vals, list) or not vals or set(spec) != {"values"}:
            raise ScenarioError([f"{where}.values: a non-empty list, alone (no low/high/dist)"])
        return [vals[min(int(x * len(vals)), len(vals) - 1)] for x in u]
    dist = spec.get("dist", "uniform")
    lo, hi = spec.get("low"), spec.get("high")
    for name, v in (("low", lo), ("high", hi)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScenarioError([f"{where}.{name} = {v!r}: a finite number"])
    if not lo < hi:
        raise ScenarioError([f"{where}: low = {lo!r} must be below high = {hi!r}"])
    if dist == "uniform":
        return [float(lo + (hi - lo) * x) for x in u]
    if dist == "loguniform":
        if lo <= 0:
            raise ScenarioError([f"{where}.low = {lo!r}: a log-uniform range must be above 0"])
        return [float(math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * x)) for x in u]
    if dist == "integer":
        if int(lo) != lo or int(hi) != hi:
            raise ScenarioError([f"{where}: an integer range needs whole low and high, got {lo!r}, {hi!r}"])
        span = int(hi) - int(lo) + 1
        return [int(lo) + min(int(x * span), span - 1) for x in u]
    raise ScenarioError([f"{where}.dist = {dist!r}: allowed 'uniform', 'loguniform', 'integer'"])


def combine(*blocks: list[dict]) -> list[dict]:
    """The product of point sets (the first block varies slowest); a key in two blocks is an error.

    >>> combine([{"a": 1}, {"a": 2}], [{"b": 3}])
    [{'a': 1, 'b': 3}, {'a': 2, 'b': 3}]
    """
    blocks = [b for b in blocks if b]
    if not blocks:
        return [{}]
    _check_blocks(blocks)
    out = [{}]
    for b in blocks:
        out = [{**a, **p} for a in out for p in b]
    return out



class Block(abc.ABC):
    """A point set made one point at a time: ``len``, ``block[i]`` (a new dict each time) and
    iteration, in the order of the list function it stands for. Subclasses: :class:`GridBlock`,
    :class:`ListBlock`, :class:`SampleBlock`, :class:`Product`."""

    keys: tuple

    @abc.abstractmethod
    def __len__(self) -> int:
        """How many points."""

    @abc.abstractmethod
    def __getitem__(self, i: int) -> dict:
        """Point ``i`` (a new dict)."""

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def __bool__(self) -> bool:
        return len(self) > 0


class GridBlock(Block):
    """:func:`grid` without building it: point ``i`` from its digits in the mixed radix of the
    lists (the last key varies fastest). More than :data:`MAX_POINTS` is refused.

    >>> g = GridBlock({"a": [1, 2], "b": [3, 4, 5]})
    >>> len(g), g[4], list(g) == grid({"a": [1, 2], "b": [3, 4, 5]})
    (6, {'a': 2, 'b': 4}, True)
    """

    def __init__(self, vary: dict[str, list], where: str = "grid"):
        n = grid_size(vary)
        if n > MAX_POINTS:
            raise ScenarioError([f"{where}: {n:,} points ({' x '.join(str(len(v)) for v in vary.values())}), more "
                                 f"than {MAX_POINTS:,}"])
        self.keys = tuple(vary)
        self._lists = [list(vary[k]) for k in self.keys]
        self._n = n

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int) -> dict:
        if not 0 <= i < self._n:
            raise IndexError(i)
        vals = []
        for lst in reversed(self._lists):
            i, j = divmod(i, len(lst))
            vals.append(lst[j])
        return dict(zip(self.keys, reversed(vals)))

    def __iter__(self):
        return iter_grid(dict(zip(self.keys, self._lists)))


class ListBlock(Block):
    """Points given whole (:func:`zipped`'s): kept as they are."""

    def __init__(self, points: list[dict]):
        self._points = points
        self.keys = tuple(points[0]) if points else ()

    def __len__(self) -> int:
        return len(self._points)

    def __getitem__(self, i: int) -> dict:
        return dict(self._points[i])


class SampleBlock(Block):
    """:func:`sampled` held as one list per key, not a dict per point.

    >>> r = {"rotor.rpm": {"low": 280, "high": 320}}
    >>> list(SampleBlock(r, 4, "lhs", seed=1)) == sampled(r, 4, "lhs", seed=1)
    True
    """

    def __init__(self, ranges: dict[str, dict], n: int, method: str = "lhs", seed: int = 0, where: str = "sample"):
        self.keys, self._cols = _sample_columns(ranges, n, method, seed, where)

    def __len__(self) -> int:
        return len(self._cols[0])

    def __getitem__(self, i: int) -> dict:
        return {k: col[i] for k, col in zip(self.keys, self._cols)}


class Product(Block):
    """:func:`combine` without building it: the product of blocks, the first varying slowest;
    a key in two blocks is an error, and so is more than :data:`MAX_POINTS` points.

    >>> p = Product(GridBlock({"a": [1, 2]}), ListBlock([{"b": 3}, {"b": 4}]))
    >>> len(p), p[1], list(p) == combine(grid({"a": [1, 2]}), [{"b": 3}, {"b": 4}])
    (4, {'a': 1, 'b': 4}, True)
    """

    def __init__(self, *blocks):
        self._blocks = [b if isinstance(b, Block) else ListBlock(list(b)) for b in blocks if len(b)]
        _check_blocks(self._blocks)
        self.keys = tuple(k for b in self._blocks for k in b.keys)
        self._n = math.prod(len(b) for b in self._blocks)  # 1 without blocks: the base scenario alone

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int) -> dict:
        if not 0 <= i < self._n:
            raise IndexError(i)
        parts = []
        for b in reversed(self._blocks):
            i, j = divmod(i, len(b))
            parts.append(b[j])
        out: dict = {}
        for part in reversed(parts):
            out.update(part)
        return out



def _check_blocks(blocks) -> None:
    """The checks of :func:`combine`: no key in two blocks, at most :data:`MAX_POINTS` in all."""
    seen: set = set()
    for b in blocks:
        keys = set(b[0])
        dup = keys & seen
        if dup:
            raise ScenarioError([f"sweep: {', '.join(sorted(dup))} is varied in two blocks (grid, zip, sample, "
                                 f"--vary): vary each key in one"])
        seen |= keys
    n = math.prod(len(b) for b in blocks)
    if n > MAX_POINTS:
        raise ScenarioError([f"sweep: {n:,} points ({' x '.join(str(len(b)) for b in blocks)}), more than "
                            f"{MAX_POINTS:,}"])


# -- the sweep file ---------------------------------------------------------------------------
#: Top-level keys of a sweep file.
SWEEP_KEYS = ("scenario", "seed", "seeds", "limits", "set", "grid", "zip", "sample")
#: What ``limits`` may be: the closed-form limits every run's summary has, or also the
#: discrete-event budget (``latency-model budget``'s searches, seconds per point).
LIMIT_MODES = ("summary", "des")


def load_sweep(path) -> dict:
    """Read and check a sweep file (TOML). Returns ``{"scenario": Path, "seed", "seeds",
    "limits", "set": {key: value}, "blocks": [Block, ...], "varied": [keys]}``; the blocks
    make their points one at a time (:class:`Block`), none is built here.

    The format (keys in quotes are dotted scenario keys)::

        scenario = "paper_2011.toml"      # relative to the sweep file
        seed = 1                          # the sweep's seed: samples and derived seeds
        seeds = "derived"                 # or "scenario" (every point the scenario's seed)
        limits = "summary"                # or "des": also the discrete-event budget per point

        [set]                             # every point
        duration_s = 0.5
        "flap.enabled" = false

        [grid]                            # every combination
        "uart.baud" = [230400, 256000]

        [zip]                             # element by element
        "rotor.rpm" = [280.0, 300.0]
        "clock.samples_per_rev" = [64, 60]

        [sample]                          # random or Latin-hypercube samples
        method = "lhs"
        n = 100
        keys = { "timing.isr_latency_s" = { low = 0.5e-6, high = 2e-6 } }
    """

    path = Path(path)
    data = _toml_loads(read_text_bounded(path), str(path))
    unknown = [k for k in data if k not in SWEEP_KEYS]
    if unknown:
        raise ScenarioError([f"{path}: unknown key {k!r} (allowed {', '.join(SWEEP_KEYS)})" for k in unknown])
    if "scenario" not in data or not isinstance(data["scenario"], str) or not data["scenario"].strip():
        raise ScenarioError([f"{path}: scenario = the scenario file to sweep (a path, relative to the sweep file)"])
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ScenarioError([f"seed = {seed!r}: a whole number from 0 to 2**63 - 1"])
    seeds = data.get("seeds", "derived")
    if seeds not in SEED_POLICIES:
        raise ScenarioError([f"seeds = {seeds!r}: allowed {', '.join(map(repr, SEED_POLICIES))}"])
    limits = data.get("limits", "summary")
    if limits not in LIMIT_MODES:
        raise ScenarioError([f"limits = {limits!r}: allowed {', '.join(map(repr, LIMIT_MODES))}"])
    # Keys may be quoted ("uart.baud" = ...) or TOML-dotted (uart.baud = ..., a nested
    # table): both are flattened to dotted keys. A table with a ``kind`` is a value (an
    # input signal, ``{kind = "chirp", ...}``), set whole.
    sets = _flatten(_table_of(data, "set"), lambda v: not isinstance(v, dict) or "kind" in v)
    blocks = []
    g = _flatten(_table_of(data, "grid"), _is_leaf_list)
    if g:
        blocks.append(GridBlock({k: _values(v, f"grid.{k}") for k, v in g.items()}))
    z = _flatten(_table_of(data, "zip"), _is_leaf_list)
    if z:
        blocks.append(ListBlock(zipped({k: _values(v, f"zip.{k}") for k, v in z.items()})))
    s = _table_of(data, "sample")
    if s:
        extra = set(s) - {"method", "n", "keys"}
        if extra:
            raise ScenarioError([f"sample: unknown {', '.join(sorted(extra))} (allowed method, n, keys)"])
        keys = s.get("keys")
        if not isinstance(keys, dict) or not keys:
            raise ScenarioError(["sample.keys: a table of dotted keys and their ranges"])
        keys = _flatten(keys, lambda v: not isinstance(v, dict) or bool({"low", "high", "values"} & set(v)))
        blocks.append(SampleBlock(keys, s.get("n", 0), s.get("method", "lhs"), seed))
    varied = [k for b in blocks for k in b[0]]
    scenario = (path.parent / data["scenario"]).resolve() if not Path(data["scenario"]).is_absolute() \
        else Path(data["scenario"])
    return {"scenario": scenario, "seed": seed, "seeds": seeds, "limits": limits, "set": sets,
            "blocks": blocks, "varied": varied}


def _is_leaf_list(v) -> bool:
    return not isinstance(v, dict)


def _flatten(t: dict, is_leaf, prefix: str = "") -> dict:
    """Nested tables to dotted keys, down to the leaves ``is_leaf`` says are values."""
    out: dict = {}
    for k, v in t.items():
        key = f"{prefix}{k}"
        if is_leaf(v):
            out[key] = v
        else:
            out.update(_flatten(v, is_leaf, key + "."))
    return out


def _table_of(data: dict, name: str) -> dict:
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise ScenarioError([f"{name}: expected a table, got {type(t).__name__}"])
    return t


def _values(v, where: str) -> list:
    if not isinstance(v, list) or not v:
        raise ScenarioError([f"{where} = {v!r}: a non-empty list of values"])
    return v
