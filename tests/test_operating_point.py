"""The study flows: the pressure sweep's chosen pressure is the supply pressure of datagen,
identify, tune and bench unless the manifest pins one (``operating_pressure``)."""

from __future__ import annotations

import pytest

from hydrocli import manifest
from hydrocli.errors import ManifestError
from hydrocli.manifest import Bench
from hydrocli.plant import nonlinear as nl
from hydrocli.plant.context import at_operating_point, at_relief, at_supply
from hydrocli.sources import stage_context
from hydrocli.stages import OPERATING_STAGES, physics
from hydrocli.stages.registry import STAGES
from tests.conftest import load_builtin

SWEPT = {"pressure_sweep": {"operating_pressure": 5.5e6, "relief_setting": 5.1e6}}


def test_sweep_feeds_the_operating_stages_implicitly(write_manifest):
    m = manifest.load(write_manifest(load_builtin()))
    for stage in OPERATING_STAGES:
        assert "pressure_sweep" in m.stages[stage].reads, stage
    assert "pressure_sweep" not in m.stages["orthogonal"].reads


def test_a_pinned_pressure_cuts_the_link(write_manifest):
    data = load_builtin()
    data["operating_pressure"] = "5 MPa"
    m = manifest.load(write_manifest(data))
    assert m.model.operating_pressure == 5e6
    assert all("pressure_sweep" not in m.stages[s].reads for s in OPERATING_STAGES)


def test_a_bad_operating_pressure_names_the_key(write_manifest):
    data = load_builtin()
    data["operating_pressure"] = "best"
    with pytest.raises(ManifestError, match="operating_pressure"):
        manifest.load(write_manifest(data))


def test_operating_point_sources():
    bench = Bench()
    plant = physics.from_bench(bench)
    pinned = physics.operating_point(5e6, bench)
    assert pinned.source == "operating_pressure" and pinned.supply_pressure == 5e6
    # the relief cracks below the gauge pressure by the override at the pump's flow
    assert nl.settled_supply_pressure(plant, pinned.relief_setting) == pytest.approx(5e6)
    assert pinned.relief_setting < 5e6
    fallback = physics.operating_point("sweep", bench)
    assert fallback.source == "bench.relief.pressure" and fallback.relief_setting == 6e6
    swept = physics.operating_point("sweep", bench, SWEPT)
    assert (swept.source, swept.supply_pressure, swept.relief_setting) == (
        "pressure_sweep",
        5.5e6,
        5.1e6,
    )
    own = physics.operating_point("sweep", bench, SWEPT, override=4e6, override_key="k")
    assert own.source == "k" and own.relief_setting == 4e6


def test_context_round_trip():
    plant = physics.from_bench(Bench())
    a = at_supply(plant, 5.2e6, "x")
    b = at_relief(plant, a.relief_setting, "x")
    assert b.supply_pressure == pytest.approx(5.2e6)
    assert at_operating_point(plant, a).p_relief == a.relief_setting
    assert set(a.as_results()) == {
        "operating_pressure",
        "operating_pressure_source",
        "operating_pressure_detail",
        "relief_setting",
    }


def test_every_operating_stage_gets_the_bench_at_that_point(write_manifest):
    m = manifest.load(write_manifest(load_builtin()))
    for stage in OPERATING_STAGES:
        ctx = stage_context(m, stage, STAGES[stage], SWEPT)
        assert ctx.bench.relief.pressure == 5.1e6, stage
        assert ctx.operating_point.source == "pressure_sweep"
    ctx = stage_context(m, "orthogonal", STAGES["orthogonal"], {})
    assert ctx.operating_point is None and ctx.bench.relief.pressure == m.bench.relief.pressure


def test_quick_run_records_the_chain(quick_run):
    from hydrocli import artefacts

    sweep = artefacts.read(quick_run.out / "pressure_sweep.h5", "pressure_sweep").results
    for stage in OPERATING_STAGES:
        r = artefacts.read(quick_run.out / f"{stage}.h5", stage).results
        assert r["operating_pressure"] == sweep["operating_pressure"], stage
        assert r["relief_setting"] == sweep["relief_setting"], stage
        assert r["operating_pressure_source"] == "pressure_sweep", stage
