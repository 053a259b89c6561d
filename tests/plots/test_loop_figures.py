"""The loop command's figures drawn by a child forked before the study
(:class:`latency_model.plots.loop.LoopPngsBeside`): the same files as :func:`~latency_model.plots.loop.loop_pngs`,
with or without the early root loci, and no child left behind."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from latency_model.control.linear import DataSystem, IndividualBladeLaw, blade_flap_plant, build_loop
from latency_model.physics.flap import FlapCoefficients
from latency_model.plots.loop import LoopPngsBeside, figure_tracks, loop_pngs
from latency_model.studies.loop import DesPoint

G_DES = 4.87


@pytest.fixture(scope="module")
def study():
    p = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    law = IndividualBladeLaw(k_beta_dot=1.0)
    loops = {"ideal": build_loop(plant=p, law=law, data=DataSystem.ideal()),
             "pure_delay": build_loop(plant=p, law=law, data=DataSystem.pure_delay(4.52e-3)),
             "recommended": build_loop(plant=p, law=law, data=DataSystem.pure_delay(4.6e-3))}
    runs = [DesPoint(gain=g, pole_rad_s=complex(s, 59.0), damping_ratio=-s / abs(complex(s, 59.0)),
                     frequency_hz=59.0 / (2 * math.pi), fit_residual=0.0, limit_hits={})
            for g, s in ((4.6, -0.8), (5.1, 0.7), (2.4, -6.0))]
    return SimpleNamespace(loops=loops, stable_gain_limit={"des": G_DES}, des_runs=runs, limit_mode="blade")


def _bytes(paths):
    return [(p.name, p.read_bytes()) for p in paths]


@pytest.mark.slow
@pytest.mark.parametrize("early", [False, True])
def test_the_same_files_as_drawn_here(study, tmp_path, early):
    here = tmp_path / "here"
    beside = tmp_path / "beside"
    here.mkdir()
    beside.mkdir()
    want = _bytes(loop_pngs(study, here))
    with LoopPngsBeside(beside) as pngs:
        if early:
            pngs.limit_known(study.loops, G_DES, "blade")
        got = _bytes(pngs(study))
    assert got == want and [n for n, _ in got] == ["loop_root_locus.png", "loop_damping.png"]


def test_early_tracks_of_another_limit_are_not_used(study, tmp_path):
    tr = figure_tracks(study.loops, G_DES, "blade")
    assert list(tr) == ["locus", "damping"] and list(tr["locus"]) == ["ideal", "pure_delay"]
    assert len(tr["locus"]["ideal"]) == 59 and len(tr["damping"]["ideal"]) == 39
    with LoopPngsBeside(tmp_path) as pngs:
        pngs.limit_known(study.loops, 2 * G_DES, "blade")  # not the study's limit: drawn from the study
        paths = pngs(study)
    ref = tmp_path / "ref"
    ref.mkdir()
    assert _bytes(paths) == _bytes(loop_pngs(study, ref))


def test_leaving_without_a_study_stops_the_child(tmp_path, children):
    before = children()  # other tests' processes (a pool) may live on in this worker
    with LoopPngsBeside(tmp_path):
        assert children() - before  # the figures' child
    assert children() <= before  # stopped and reaped
    assert list(tmp_path.iterdir()) == []
