"""Which parameters identify frees: the manifest's list, else the orthogonal selection completed
with a gain parameter and the slow pole; and whether the estimation window can estimate them
(local identifiability at nominal, :mod:`hydrocli.ident.identifiability`)."""

from __future__ import annotations

import numpy as np

from hydrocli.errors import InputError
from hydrocli.ident import identifiability
from hydrocli.ident.preprocess import Prepared
from hydrocli.plant.linear import LinearModel
from hydrocli.plant.params import GAIN_PARAMETERS
from hydrocli.stages.base import StageContext
from hydrocli.stages.identify.estimation import Record, warn
from hydrocli.stages.identify.params import Params

#: Parameters the identifiability analysis looks at beside the free ones.
IDENTIFIABILITY_CANDIDATES = ("K_q", "K_ce", "omega_r", "omega_h", "xi_h")


def free_parameters(params: Params, ctx: StageContext) -> tuple[list[str], str]:
    """The free parameters and where they come from: the manifest's ``parameters`` win; else
    the orthogonal selection; else an error."""
    if params.parameters is not None:
        return list(params.parameters), "manifest"
    orth = ctx.inputs.get("orthogonal")
    if orth is None:
        raise InputError(
            "stages.identify: no parameters to identify: set stages.identify.parameters, or add "
            "the orthogonal artefact to stages.identify.reads"
        )
    selected = list(orth.results.get("selected") or [])
    fields = LinearModel.__dataclass_fields__
    free: list[str] = []
    for n in selected:
        if n not in fields:
            warn(f"orthogonal selection {n!r} is not a model parameter: skipped")
        elif n in GAIN_PARAMETERS and any(f in GAIN_PARAMETERS for f in free):
            warn(f"{n} is confounded with {free} through the gain: kept at nominal")
        else:
            free.append(n)
    if not free:
        raise InputError(
            f"{orth.path}: the orthogonal artefact selects no usable parameter ({selected}); "
            "set stages.identify.parameters"
        )
    gain = params.gain_parameter
    if gain is not None and not any(f in GAIN_PARAMETERS for f in free):
        free.append(gain)
        warn(
            f"the orthogonal selection {free[:-1]} has no parameter that moves the static "
            f"gain: {gain} is freed beside it (stages.identify.gain_parameter)"
        )
    if params.slow_pole and "omega_r" not in free:
        free.append("omega_r")
        warn(
            f"the orthogonal selection {selected} leaves out the slow pole omega_r, which sets "
            "the static gain with the gain parameter: it is freed too (stages.identify.slow_pole)"
        )
    return free, "orthogonal"


def estimability(model: LinearModel, free: list[str], prep: Prepared, rec: Record) -> dict:
    """Which of ``free`` the estimation window can estimate, at nominal, on its own input.

    Advisory: a parameter found not estimable gets a warning, not a fixed value -- the analysis
    is local to the nominal model, and a nominal far from the plant can make two parameters look
    like one that the fit then separates (measured: on a 4 s closed-loop record, fixing omega_r
    at nominal because it acts as one with K_q there drops the validation fit from above 30 % to
    7 %); the fit's own correlation (``confounded``) acts on the estimate.  Output noise: the
    record's (datagen's ``noise_std``), else 0.1 % of the output's RMS (hydrocli's choice: a
    noise-free record would pin everything).
    """
    u, y = prep.u[prep.estimation], prep.y[prep.estimation]
    noise = float((getattr(rec.dg, "results", None) or {}).get("noise_std") or 0.0) * rec.K_fF
    sigma = noise if noise > 0 else 1e-3 * float(np.sqrt(np.mean(np.square(y))))
    names = list(dict.fromkeys([*free, *IDENTIFIABILITY_CANDIDATES]))
    a = identifiability.analyse_model(model, names, u, prep.dt, sigma)
    estimable, doubtful = identifiability.decide(a, free)
    for d in doubtful:
        warn(f"identifiability at nominal on the estimation window: {d}")
    return {**a.as_dict(), "free": list(free), "free_estimable": estimable}
