"""The closed-form limits kept per process are the ones computed afresh."""

import dataclasses

import pytest

from latency_model import limits
from latency_model.results.timing import cycle_basis
from latency_model.runner import Model
from latency_model.scenario import from_dict


@pytest.mark.parametrize("baud, spr, rpm", [(256000, 64, 300.0), (460800, 128, 280.0), (115200, 16, 250.0)])
def test_cached_limits_equal_fresh_ones_whatever_the_points_own_setting(baud, spr, rpm):
    scn = from_dict({"duration_s": 0.1, "flap": {"enabled": False}, "uart": {"baud": baud},
                     "clock": {"samples_per_rev": spr}, "rotor": {"rpm": rpm}})
    basis = cycle_basis(Model(scn))
    assert limits.min_baud(basis) == limits._min_baud.__wrapped__(basis)
    assert limits.max_samples_per_rev(basis) == limits._max_samples_per_rev.__wrapped__(basis, None)
    assert limits.max_rpm(basis, scn.clock.min_rpm) == limits._max_rpm.__wrapped__(basis, scn.clock.min_rpm)
    # What each does not depend on: another baud, samples per rev or speed gives the same limit.
    other = dataclasses.replace(basis, params=basis.at(2 * baud), samples_per_rev=spr // 2, rpm=rpm + 10)
    assert limits._min_baud.__wrapped__(dataclasses.replace(other, samples_per_rev=spr, rpm=rpm)) == \
        limits.min_baud(basis)
    assert limits._max_rpm.__wrapped__(dataclasses.replace(other, params=basis.params, samples_per_rev=spr),
                                       scn.clock.min_rpm) == limits.max_rpm(basis, scn.clock.min_rpm)
