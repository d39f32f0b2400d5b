"""Run responses: closed-loop poles and flags of the orthogonal-test runs."""

from __future__ import annotations

import control
import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli.control.pid import PID, discretise_plant
from hydrocli.doe import responses
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical, zoh
from hydrocli.stages.physics import from_bench

NOMINAL = from_physical(from_bench(Bench()))


@pytest.mark.parametrize("scale", [0.7, 1.0, 5.0])
@pytest.mark.parametrize("tf", [0.0, 2e-3])
def test_pole_radius_matches_the_transfer_function_loop(scale, tf):
    pid = PID.from_settings(ControllerConfig(**PAPER_GAINS, derivative_filter=tf))
    model = NOMINAL.with_(K_q=NOMINAL.K_q * scale)
    g = control.ss2tf(zoh(model.tf(), pid.sample_time))
    ref = np.max(np.abs(control.feedback(pid.tf_discrete() * g, 1).poles()))
    assert responses.pole_radius(discretise_plant(model, pid.sample_time), pid) == pytest.approx(
        ref, rel=1e-9
    )


def test_flags_and_nan_for_unstable_and_unsettled_runs():
    models = [NOMINAL, NOMINAL.with_(K_q=NOMINAL.K_q * 5)]
    runs = responses.simulate(models, ControllerConfig(**PAPER_GAINS), amplitude=1.0, duration=0.3)
    assert runs.flags[0] == 0 and runs.pole_radius[0] < 1
    assert runs.flags[1] & responses.UNSTABLE and runs.pole_radius[1] > 1
    assert responses.flag_names(int(runs.flags[1]))[0] == "unstable"
    assert all(np.isnan(v[1]) and np.isfinite(v[0]) for v in runs.values.values())
    # too short a record to settle: settling time NaN, the other responses kept
    short = responses.simulate(
        [NOMINAL], ControllerConfig(**PAPER_GAINS), amplitude=1.0, duration=0.02
    )
    assert short.flags[0] & responses.NOT_SETTLED and not short.flags[0] & responses.UNSTABLE
    assert np.isnan(short.values["settling_time"][0]) and np.isfinite(short.values["iae"][0])
    joined = responses.concat([runs, runs])
    assert joined.y.shape == (4, runs.t.size) and joined.flags.tolist() == [*runs.flags] * 2
