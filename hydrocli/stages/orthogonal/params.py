"""Manifest keys of the orthogonal stage, with the defaults and the reasons for them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from hydrocli.doe import levels
from hydrocli.manifest import StageConfig, Strict
from hydrocli.plant.params import PARAMETERS
from hydrocli.units import Duration, Force, Voltage, to_si

__all__ = ["DEFAULT_FACTORS", "DEFAULT_SCALE", "GAIN_GROUP", "UNITS", "Factor", "Params"]

#: SI unit of each linear-model parameter (x_v is normalised, so K_sv is 1/A, K_q m^3/s).
UNITS = {
    "K_a": "A/V",
    "K_sv": "1/A",
    "K_q": "m^3/s",
    "K_ce": "m^3/s/Pa",
    "A_p": "m^2",
    "K_fF": "V/N",
    "omega_m": "rad/s",
    "omega_r": "rad/s",
    "omega_h": "rad/s",
    "xi_h": "",
    "xi_m": "",
    "tau_v": "s",
}

#: Parameters that enter Eq. 12 only through the DC gain K_a K_sv K_q / K_ce A_p K_fF: from
#: a response at most one of them can be identified (the others are confounded with it).
GAIN_GROUP = ("K_a", "K_sv", "K_q", "K_ce", "A_p", "K_fF")

#: Default factors: five parameters of Eq. 12 at four levels, as multiples of the bench's
#: nominal (linearised) model.
DEFAULT_FACTORS = ("K_sv", "K_q", "K_ce", "omega_r", "omega_h")
DEFAULT_SCALE = (0.7, 0.9, 1.1, 1.3)

#: Stages whose artefacts this stage must read (others it reads are optional).
REQUIRES: tuple[str, ...] = ()


def _default_factors() -> dict[str, Any]:
    """Every default factor at :data:`DEFAULT_SCALE` times its nominal value."""
    return {name: Factor(scale=list(DEFAULT_SCALE)) for name in DEFAULT_FACTORS}


class Factor(Strict):
    """Levels of one factor: absolute values (``levels``) or multipliers (``scale``)."""

    levels: list[float | str] | None = Field(
        None, description="absolute level values, with units (e.g. '214 rad/s'); bare = SI"
    )
    scale: list[float] | None = Field(
        None, description="levels as multiples of the nominal model's value"
    )

    @model_validator(mode="after")
    def _one_kind(self) -> Factor:
        given = [k for k in ("levels", "scale") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of 'levels' (absolute) or 'scale' (x nominal)")
        values = getattr(self, given[0])
        if len(values) < 2:
            raise ValueError(f"'{given[0]}' needs at least 2 levels, got {len(values)}")
        if self.scale is not None:
            _check_positive("scale", self.scale)
        return self

    @property
    def count(self) -> int:
        """Number of levels of the factor."""
        return len(self.levels if self.levels is not None else self.scale or [])


def _check_positive(what: str, values: Sequence[float]) -> None:
    for i, v in enumerate(values, 1):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{what} level {i} must be a positive number, got {v!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"{what} levels must be distinct, got {list(values)}")


class Params(StageConfig):
    """Manifest keys of the ``orthogonal`` stage."""

    factors: dict[str, Factor] = Field(
        default_factory=_default_factors,
        description="linear-model parameter -> its levels (column order = factor order)",
    )
    array: str = Field(
        "auto",
        validate_default=True,
        description="orthogonal array, e.g. 'L16(4^5)', or 'auto' for the smallest that fits",
    )
    response: Literal["closed_loop_step"] = Field(
        "closed_loop_step", description="what each run simulates (the manifest's PID loop)"
    )
    amplitude: Voltage = Field(1.0, description="reference step, sensor volts (1 V = 1 kN)")
    duration: Duration = Field(2.0, description="simulated time per run")
    rank_by: Literal["overshoot", "rise_time", "settling_time", "peak", "iae"] = Field(
        "overshoot", description="response whose range R ranks the factors"
    )
    goal: Literal["min", "max"] = Field("min", description="best level: lowest or highest mean")
    select: int = Field(2, ge=1, description="how many top-ranked factors to identify")
    distinct: bool = Field(
        True, description="select at most one of the gain-only parameters (K_sv, K_q, K_ce, ...)"
    )
    pool: Literal["auto"] | int | list[str] = Field(
        "auto", description="ANOVA pooling: 'auto', a number of weakest factors, or names"
    )
    on_unstable: Literal["shrink", "refuse"] = Field(
        "shrink",
        description="when a run's closed loop is unstable: 'shrink' the spread of the 'scale' "
        "factors (in log) until every run is stable, or 'refuse' (exit 2 naming the run)",
    )
    permutations: int = Field(
        120,
        ge=1,
        description="most factor-to-column assignments the ranking is repeated under (all of "
        "them when there are fewer; else a seeded subset); 120 = every one of L16(4^5)",
    )
    robust_fraction: float = Field(
        0.8,
        gt=0,
        le=1,
        description="least fraction of assignments that must give the same selection for the "
        "ranking to count as robust (0.8: four in five)",
    )
    min_effect: float = Field(
        0.1,
        gt=0,
        lt=1,
        description="the largest R must reach this fraction of the response's spread over the "
        "runs (max - min); below it no factor's main effect stands out (R ~ 0)",
    )
    min_spread: float = Field(
        1e-3,
        gt=0,
        lt=1,
        description="the response must vary over the runs by at least this fraction of its "
        "largest magnitude; below it (0.1 %: numerical noise) there is nothing to rank",
    )
    sensitivity_step: float = Field(
        0.05, gt=0, le=0.5, description="step in ln(parameter) of the local sensitivities"
    )
    fallback: Literal["sensitivity"] | list[str] = Field(
        "sensitivity",
        description="selection when the test gives no conclusion: the largest local "
        "sensitivities at nominal, or these parameter names",
    )
    check_force: Force | None = Field(
        None,
        description="step of the nominal-model check against the nonlinear plant (default "
        "0.5 % of the sensor range: small enough to stay linear)",
    )
    nominal_tolerance: float = Field(
        5.0,
        gt=0,
        description="largest difference [% of the step] between the nominal linear model's "
        "and the nonlinear plant's closed-loop step (5 %: overshoots agree within a few points)",
    )

    @field_validator("factors", mode="before")
    @classmethod
    def _lists_are_levels(cls, v: Any) -> Any:
        if isinstance(v, dict):
            return {k: ({"levels": x} if isinstance(x, list) else x) for k, x in v.items()}
        return v

    @field_validator("factors")
    @classmethod
    def _known_and_si(cls, v: dict[str, Factor]) -> dict[str, Factor]:
        if not v:
            raise ValueError("give at least one factor")
        out = {}
        for name, f in v.items():
            if name not in PARAMETERS:
                known = ", ".join(PARAMETERS)
                raise ValueError(f"factor {name!r} is not a linear-model parameter ({known})")
            if f.levels is None:
                out[name] = f
                continue
            unit = UNITS[name] or "dimensionless"
            try:
                si = [to_si(x, unit) for x in f.levels]
                _check_positive("", si)
            except ValueError as exc:
                raise ValueError(f"factor {name!r}: {str(exc).strip()}") from None
            out[name] = Factor(levels=list[float | str](si))
        return out

    @field_validator("array")
    @classmethod
    def _array_fits(cls, v: str, info: ValidationInfo) -> str:

        factors = info.data.get("factors")
        if not factors:
            return v
        counts = [f.count for f in factors.values()]
        if v.strip().lower() == "auto":
            levels.smallest_fitting_name(counts)
            return "auto"
        name = levels.resolve(v)  # from the static table: no array is built to validate
        if levels.assign(name, counts) is None:
            have = ", ".join(str(n) for n in levels.LEVELS[name])
            need = ", ".join(f"{k}: {f.count}" for k, f in factors.items())
            raise ValueError(
                f"{name} has no room for these factors (levels {need}; its columns have "
                f"{have} levels); change the level counts or use 'auto'"
            )
        return name

    @field_validator("select")
    @classmethod
    def _select_fits(cls, v: int, info: ValidationInfo) -> int:
        factors = info.data.get("factors")
        if factors and v > len(factors):
            raise ValueError(f"select={v} exceeds the {len(factors)} factors")
        return v

    @field_validator("pool")
    @classmethod
    def _pool_known(cls, v: Any, info: ValidationInfo) -> Any:
        factors = info.data.get("factors")
        if factors and isinstance(v, list):
            bad = [f for f in v if f not in factors]
            if bad:
                raise ValueError(f"cannot pool {bad}: not factors ({', '.join(factors)})")
            if len(set(v)) >= len(factors):
                raise ValueError("cannot pool every factor")
        if factors and isinstance(v, int) and not 0 <= v < len(factors):
            raise ValueError(f"pool must be between 0 and {len(factors) - 1}, got {v}")
        return v

    @field_validator("fallback")
    @classmethod
    def _fallback_known(cls, v: Any) -> Any:
        if isinstance(v, list):
            bad = [n for n in v if n not in PARAMETERS]
            if bad or not v:
                raise ValueError(
                    f"fallback {bad or v} must name linear-model parameters "
                    f"({', '.join(PARAMETERS)})"
                )
        return v
