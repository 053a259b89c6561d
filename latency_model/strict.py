"""The base of every validated scenario table: strict, finite and closed.

:class:`StrictModel` is what a section of a scenario (:mod:`latency_model.scenario`) and a
``[[faults]]`` entry (:mod:`latency_model.faults.spec`) share:

* ``strict``: no boolean taken as a number, no number as a boolean, no ``"3"`` as 3 (TOML
  has real types), and a boolean refused even where a ``Literal[1, 2]`` would take it
  (``True == 1`` in Python);
* ``allow_inf_nan=False``: every float is finite;
* ``extra="forbid"``: an unknown key is an error that names it.
"""

from __future__ import annotations

import typing

from pydantic import BaseModel, ConfigDict, model_validator


def admits_bool(ann) -> bool:
    """Whether a field annotation takes a boolean (``bool`` anywhere in it)."""
    if ann is bool:
        return True
    return any(admits_bool(a) for a in typing.get_args(ann))


class StrictModel(BaseModel):
    """A pydantic model that is strict, finite and closed (module docstring)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False, strict=True, defer_build=True,
                              allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _bool_is_not_a_number(cls, data):
        # Strict mode already refuses a bool for an int or a float; a Literal[1, 2]
        # would still take True (True == 1 in Python).
        if isinstance(data, dict):
            for k, v in data.items():
                f = cls.model_fields.get(k) if isinstance(k, str) else None
                if isinstance(v, bool) and f is not None and not admits_bool(f.annotation):
                    raise ValueError(f"{k} = {str(v).lower()}: a boolean is not allowed here "
                                     f"(booleans are not numbers)")
        return data
