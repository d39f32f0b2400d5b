"""The tune stage's robustness option: Monte Carlo over plant spreads on any executor."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_GAINS
from pydantic import ValidationError

from hydrocli import artefacts
from hydrocli.control.robustness import METRICS
from hydrocli.executors import get_executor
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.stages.base import StageContext
from hydrocli.stages.tune import stage as tune

SMALL = {
    "model": "nominal",
    "duration": 0.3,
    "controllers": ["pid", "bppid"],
    "scenarios": [{"name": "unit_step"}, {"name": "force_5kN", "force": "5 kN"}],
    "robustness": {"draws": 6, "scenario": "force_5kN", "spreads": {"K_q": 0.15, "omega_h": 0.1}},
}


def _run(options: dict | None = None, **change) -> tuple[tune.Params, object]:
    params = tune.Params.model_validate({**SMALL, **change})
    ctx = StageContext(
        "tune", Bench(), ControllerConfig(**PAPER_GAINS), 7, executor=get_executor(options)
    )
    return params, tune.run(params, ctx)


@pytest.fixture(scope="module")
def serial():
    return _run()


def test_distributions_per_controller(serial):
    _, out = serial
    rob = out.results["robustness"]
    assert rob["draws"] == 6 and rob["scenario"] == "force_5kN" and rob["centre"] == "nominal"
    assert set(rob["summary"]) == {"pid", "bppid"}
    for name in ("pid", "bppid"):
        st = rob["summary"][name]["settling_time"]
        assert st["p05"] <= st["median"] <= st["p95"]
        for metric in METRICS:
            assert out.datasets[f"robustness/{name}/{metric}"].data.shape == (6,)
    f = out.datasets["robustness/factors"].data
    assert f.shape == (6, 2) and np.ptp(f[:, 0]) > 0
    # the spread moves the response: not every draw settles at the same time
    assert np.ptp(out.datasets["robustness/pid/settling_time"].data) > 0
    assert "median" in rob["verdict"]


def test_artefact_identical_on_processes_and_figure_made(serial, tmp_path):
    _, a = serial
    _, b = _run({"executor": {"kind": "processes", "workers": 2, "batch_size": 2}})
    paths = []
    for name, out in (("serial", a), ("processes", b)):
        p = tmp_path / f"{name}.h5"
        artefacts.write(p, "tune", out, {"params": {}, "seed": 7, "inputs": {}})
        paths.append(p)
    assert paths[0].read_bytes() == paths[1].read_bytes()
    art = artefacts.read(paths[0], "tune")
    assert "robustness" in tune.figures(art)
    assert "## Robustness" in tune.summary_markdown(art)


def test_seed_changes_the_draws(serial):
    _, a = serial
    params = tune.Params.model_validate(SMALL)
    b = tune.run(params, StageContext("tune", Bench(), ControllerConfig(**PAPER_GAINS), 8))
    assert not np.array_equal(
        a.datasets["robustness/factors"].data, b.datasets["robustness/factors"].data
    )


def test_off_by_default():
    params = tune.Params.model_validate({k: v for k, v in SMALL.items() if k != "robustness"})
    assert params.robustness is None


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"scenario": "nope"}, "not a scenario"),
        ({"spreads": {"K_zz": 0.1}}, "unknown parameter"),
        ({"draws": 1}, "greater than or equal"),
    ],
)
def test_bad_settings(bad, match):
    with pytest.raises(ValidationError, match=match):
        tune.Params.model_validate({**SMALL, "robustness": {**SMALL["robustness"], **bad}})
