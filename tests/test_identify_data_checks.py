"""Issue 25, item 2: recordings judged by their data (coherence band, residual checks, feedback)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from hydrocli import artefacts
from hydrocli.cli import app
from hydrocli.ident import audit as ia
from hydrocli.stages.base import Dataset
from hydrocli.stages.identify.data_checks import FEEDBACK_Z, crossover_agreement, feedback_test

DATA = Path(__file__).parent / "data"


def _run(cli, tmp_path: Path, name: str, file: str, command: bool, configuration=None) -> dict:
    shutil.copy(DATA / file, tmp_path / file)
    imp = {"file": file, "time": "time_s", "input": "valve_V", "force": "force_N"}
    if command:
        imp["command"] = "command_N"
    if configuration:
        imp["configuration"] = configuration
    doc = {
        "experiment": name,
        "output": f"out_{name}",
        "controller": {"kp": 0.5, "ki": 0.01, "kd": 0.0, "output_limit": "24 V"},
        "artefacts": {"datagen": "datagen.h5", "identify": "identify.h5"},
        "stages": {
            "datagen": {"writes": "datagen", "import": imp},
            "identify": {
                "reads": ["datagen"],
                "writes": "identify",
                "parameters": ["K_q", "omega_r", "omega_h"],
            },
        },
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    res = cli("run-all", str(path), "-q")
    assert res.exit_code == 0, res.output
    return artefacts.read(tmp_path / f"out_{name}" / "identify.h5").results


@pytest.fixture(scope="module")
def closed(tmp_path_factory):
    runner = CliRunner()

    def cli(*a):
        return runner.invoke(app, list(a), catch_exceptions=False)

    d = tmp_path_factory.mktemp("imp")
    return {
        "command": _run(cli, d, "cl", "recording_closed_loop.csv", True),
        "undeclared": _run(cli, d, "cu", "recording_closed_loop.csv", False),
        "open": _run(cli, d, "ol", "recording_open_loop.csv", False),
    }


def _check(r: dict, name: str) -> dict:
    return next(c for c in r["checks"] if c["name"] == name)


def test_a_closed_loop_import_warns_of_the_static_gain_bias_with_the_remedy(closed):
    """A valve lag and Coulomb friction, PI in closed loop, recorded with its command."""
    r = closed["command"]
    c = _check(r, "closed_loop_gain_bias")
    assert not c["passed"] and "the command column" in c["message"]
    assert "open-loop record" in c["message"] and "instrumental variables" in c["message"]
    assert r["experiment"]["configuration"] == "closed_loop"
    # friction and the loop leave the residuals correlated with the input they follow
    c = _check(r, "input_residual_independence")
    assert not c["passed"] and c["value"] > c["limit"]


def test_the_validated_band_is_where_the_data_are_coherent(closed):
    for r in closed.values():
        band = r["audit"]["band"]
        assert band["high_reason"] == "coherence of the data >= 0.8"
        assert band["high"] == pytest.approx(r["audit"]["coherence"]["top"])
        assert band["high"] < np.pi / 0.002 / 3  # far below the 1571 rad/s Nyquist
        assert band["low"] >= r["audit"]["coherence"]["low"]
    # the closed loop's 2 rad/s crossover lies below the data's coherent band: not identified
    c = _check(closed["command"], "crossover_in_band")
    assert not c["passed"] and "below the validated band's bottom" in c["message"]


def test_feedback_is_detected_in_a_record_that_does_not_say(closed):
    r = closed["undeclared"]
    assert r["experiment"]["configuration"] == "closed_loop"
    assert r["experiment"]["configuration_source"].startswith("detected")
    assert r["experiment"]["feedback_test"]["z"] < -FEEDBACK_Z  # negative feedback
    assert not _check(r, "closed_loop_gain_bias")["passed"]


def test_an_open_loop_record_passes_and_is_not_taken_for_closed_loop(closed):
    r = closed["open"]
    assert r["experiment"]["configuration"] == "open_loop"
    assert abs(r["experiment"]["feedback_test"]["z"]) <= FEEDBACK_Z
    assert _check(r, "closed_loop_gain_bias")["passed"]
    assert _check(r, "input_residual_independence")["passed"]


def test_residual_whiteness_is_a_check_that_fails_on_a_structure_mismatch(closed):
    """Friction is not in Eq. 13: the residuals stay coloured, and the check says so."""
    c = _check(closed["open"], "residual_whiteness")
    assert not c["passed"] and c["value"] > c["limit"] and "missed dynamics" in c["message"]


def test_feedback_test_on_known_signals():
    rng = np.random.default_rng(3)
    n = 3000
    u = np.repeat(rng.uniform(-1, 1, n // 10), 10)
    y = np.convolve(u, np.exp(-np.arange(50) / 10.0), mode="full")[:n] * 0.1
    y[1:] = y[:-1]  # strictly proper: y(t) from u up to t - 1
    y += 0.05 * rng.normal(size=n)
    _, z_open = feedback_test(u, y)
    assert abs(z_open) < FEEDBACK_Z
    u_fb = u - 0.5 * y  # a proportional controller answering the measured output
    _, z_closed = feedback_test(u_fb, y)
    assert z_closed < -FEEDBACK_Z


def test_coherent_range():
    w = np.arange(1.0, 11.0)
    coh = np.array([0.5, 0.9, 0.7, 0.9, 0.85, 0.5, 0.4, 0.9, 0.3, 0.2])
    # from the first coherent bin; one bin below tolerated, two end the band
    assert ia.coherent_range(w, coh, 0.8) == (2.0, 5.0)
    assert ia.coherent_range(w, np.r_[0.9, coh[1:]], 0.8) == (0.0, 5.0)  # coherent from below
    assert ia.coherent_range(w, np.zeros(10), 0.8) is None
    b = ia.valid_band(5.0, 0.01, 300.0, (3.0, 40.0), 0.8)
    assert (b.low, b.high) == (3.0, 40.0) and b.high_reason == "coherence of the data >= 0.8"
    assert b.low_reason == "coherence of the data >= 0.8"
    b = ia.valid_band(5.0, 0.01, 300.0, (0.5, 40.0), 0.8)
    assert b.low == pytest.approx(2 * np.pi / 5.0) and b.low_reason == "estimation window"


def test_the_model_is_judged_against_the_data_at_the_loop_crossover():
    w = np.geomspace(1.0, 1e3, 50)
    model = -20 * np.log10(w)  # an integrator
    ds = {
        "audit/omega": Dataset(w, "rad/s", ""),
        "audit/model/magnitude": Dataset(model, "dB", ""),
        "audit/data/omega": Dataset(w, "rad/s", ""),
        "audit/data/magnitude": Dataset(model + 2.0, "dB", ""),
    }
    audit = {"crossover": {"model": 30.0}, "band": {"low": 2.0, "high": 200.0}}
    ok = crossover_agreement(audit, ds, 6.0)
    assert ok["passed"] and ok["value"] == pytest.approx(2.0)
    ds["audit/data/magnitude"] = Dataset(model + 28.0, "dB", "")  # the 28 dB
    bad = crossover_agreement(audit, ds, 6.0)
    assert not bad["passed"] and "-28 dB from the data's own estimate" in bad["message"]
    assert crossover_agreement({**audit, "band": {"low": 2.0, "high": 25.0}}, ds, 6.0) is None
