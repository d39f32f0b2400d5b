"""Manifest keys of the ``tune`` stage: controllers, optimiser, BP-PID, scenarios."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from hydrocli.control import TRUNCATE
from hydrocli.manifest import StageConfig, Strict, defaults
from hydrocli.plant.params import PARAMETERS
from hydrocli.units import Duration, Force, Quantity, Voltage

__all__ = [
    "RobustnessSettings",
    "Params",
    "PIDGains",
    "BPPIDSettings",
    "OptimiserSettings",
    "Scenario",
    "LoopLimits",
    "default_scenarios",
]

#: Stages whose artefacts this stage must read (others it reads are optional).
REQUIRES = ("identify",)


def _range(name: str, v: tuple[float, float]) -> tuple[float, float]:
    lo, hi = v
    if not (0.0 <= lo < hi and math.isfinite(hi)):
        raise ValueError(f"{name} must be [lo, hi] with 0 <= lo < hi, got {list(v)}")
    return v


class PIDGains(Strict):
    """Fixed per-sample PID gains (Eq. 19, on the sensor-volt error, output in V)."""

    kp: float = Field(ge=0.0, description="proportional gain (per sample, Eq. 19)")
    ki: float = Field(ge=0.0, description="integral gain per sample (continuous Ki = ki/Ts)")
    kd: float = Field(ge=0.0, description="derivative gain per sample (continuous Kd = kd*Ts)")


class BPPIDSettings(Strict):
    """The BP-neural-network PID: network size, online learning and gain ranges."""

    hidden: int = Field(12, ge=1, description="hidden-layer neurons (Eq. 16)")
    learning_rate: float | None = Field(
        None,
        ge=0.0,
        description="eta of the online update (default: adaptation / (|J| x Kp span x S^2), "
        "J the plant sensitivity the update uses, S the sensor full scale [V])",
    )
    adaptation: float = Field(
        1.0,
        gt=0.0,
        description="default learning_rate as a bench-free adaptation speed: the weight step "
        "is eta |J| span e^2, so eta = adaptation / (|J| span S^2) gives every bench the same "
        "step for the same error relative to its sensor range (1: a half-range step moves "
        "the Kp output a few % of its range in a sample; measured on the half-range step: "
        "-1.5 to +15 % IAE change against the frozen network on the shipped benches, -30 to "
        "-51 % on three new ones (docs/controllers.md), where the old absolute eta = 5 "
        "pinned Kp to its range's top in one sample)",
    )
    momentum: float = Field(0.05, ge=0.0, lt=1.0, description="alpha of the online update")
    kp_range: tuple[float, float] | None = Field(
        None, description="Kp output range (default: 0 to twice the manifest PID's kp)"
    )
    ki_range: tuple[float, float] | None = Field(
        None,
        description="Ki output range, per sample (default: 0 to twice the PID's ki, "
        "or to 0.2 kp if its ki is 0)",
    )
    kd_range: tuple[float, float] | None = Field(
        None,
        description="Kd output range, per sample (default: 0 to twice the PID's kd, "
        "or to 0.2 kp if its kd is 0)",
    )
    sensitivity: Literal["model", "sign"] = Field(
        "model",
        description="plant dy/du: the model's first Markov parameter, or the sign of "
        "the measured increments (unreliable on an integrating plant)",
    )
    init_scale: float = Field(0.5, gt=0.0, description="initial weights uniform(-s, s)")
    learning: bool = Field(True, description="online learning on")
    export: Literal["trained", "initial"] = Field(
        "trained", description="weights given to the bench: after the first scenario, or initial"
    )
    credit_seeds: int = Field(
        20,
        ge=2,
        description="networks (seed 0: the tuned one) over which the learning effect is "
        "measured against a fixed PID at their initial gains and the frozen network "
        "(20: the mean's standard error is about a quarter of the seed-to-seed spread)",
    )
    max_learning_loss: float = Field(
        10.0,
        ge=0.0,
        description="largest IAE increase [%] online learning may cause on a scenario against "
        "the same network frozen before the check bppid_learning_<scenario> fails (measured "
        "on the shipped and three new benches' half-range step: from 15 % better to 51 % "
        "worse, docs/controllers.md)",
    )

    @field_validator("kp_range", "ki_range", "kd_range")
    @classmethod
    def _ok(cls, v: tuple[float, float] | None, info: Any) -> tuple[float, float] | None:
        return None if v is None else _range(info.field_name, v)

    def rate(self, sensitivity: float, kp_span: float, signal_scale: float) -> float:
        """eta of the online update: as given, or ``adaptation / (|J| span S^2)``.

        The update's weight step is ``eta e(k+1) J du/dK span`` with ``du/dK ~ e`` (Eq.
        22-24), so an absolute eta adapts at a different speed on every bench (its plant's
        sensitivity, gain range and sensor scale); normalised, the same error as a fraction of
        the sensor range moves the network's outputs by the same amount on any bench.

        Parameters
        ----------
        sensitivity : float
            |dy(k+1)/du(k)| the update uses [V/V] (1 with ``sensitivity: sign``).
        kp_span : float
            Width of the Kp output range.
        signal_scale : float
            Sensor full scale [V].

        Returns
        -------
        float

        Raises
        ------
        ValueError
            If the default is asked for but the sensitivity, span or scale is not positive.
        """
        if self.learning_rate is not None:
            return self.learning_rate
        scale = abs(sensitivity) * kp_span * signal_scale**2
        if not (math.isfinite(scale) and scale > 0.0):
            raise ValueError(
                f"bppid: no default learning_rate: |J| x Kp span x S^2 = {scale:g} (J "
                f"{sensitivity:g} V/V, span {kp_span:g}, S {signal_scale:g} V); give learning_rate"
            )
        return self.adaptation / scale

    def ranges(self, pid: tuple[float, float, float]) -> list[tuple[float, float]]:
        """The (kp, ki, kd) output ranges: as given, or 0 to twice the manifest PID's gains
        (a network output of one half then gives that PID); a gain the PID leaves at 0 gets
        0 to a tenth of kp's range, so the network may still use it.

        Parameters
        ----------
        pid : (kp, ki, kd)
            The manifest PID's per-sample gains.

        Returns
        -------
        list of (lo, hi)

        Raises
        ------
        ValueError
            If a range is left to default and the manifest PID's kp is 0.
        """
        given = (self.kp_range, self.ki_range, self.kd_range)
        if any(g is None for g in given) and not pid[0] > 0.0:
            raise ValueError(
                "bppid: the manifest PID's kp is 0, so no default gain range follows from it; "
                "give kp_range, ki_range and kd_range"
            )
        out = []
        for g, k in zip(given, pid, strict=True):
            hi = 2.0 * k if k > 0.0 else 0.2 * pid[0]
            out.append(g if g is not None else (0.0, hi))
        return out


class OptimiserSettings(Strict):
    """The PID gain search: constraints and differential-evolution budget."""

    overshoot_max: float = Field(5.0, ge=0.0, description="allowed overshoot [%]")
    effort_max: Voltage | None = Field(
        None, description="allowed peak |u| on the design step (default: effort_ratio x PID's)"
    )
    effort_ratio: float = Field(
        1.0,
        gt=0.0,
        description="default effort_max as a multiple of the manifest PID's peak |u| on the "
        "design step (1: no more effort than the PID the bench runs)",
    )
    noise_gain_max: float | None = Field(
        None,
        gt=0.0,
        description="allowed RMS of u per RMS of sensor noise [V/V] (default: noise_ratio x "
        "the manifest PID's)",
    )
    noise_ratio: float = Field(
        1.0,
        gt=0.0,
        description="default noise_gain_max as a multiple of the manifest PID's noise gain "
        "(1: no noisier valve command than the PID the bench runs)",
    )
    filter_samples: tuple[float, float] | None = Field(
        (0.5, 20.0),
        description="search the derivative filter's time constant in this range of sample "
        "periods (null: keep controller.derivative_filter)",
    )
    damping_min: float = Field(0.3, ge=0.0, lt=1.0, description="least closed-loop pole damping")
    kp_bounds: tuple[float, float] = Field((0.01, 100.0), description="kp search range")
    ki_bounds: tuple[float, float] = Field((1e-5, 10.0), description="ki search range")
    kd_bounds: tuple[float, float] = Field((1e-5, 10.0), description="kd search range")
    maxiter: int = Field(30, ge=1, description="differential-evolution generations")
    popsize: int = Field(10, ge=2, description="population per parameter")

    @field_validator("filter_samples")
    @classmethod
    def _filter(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not 0.0 < v[0] < v[1]:
            raise ValueError(f"filter_samples must be [lo, hi] with 0 < lo < hi, got {list(v)}")
        return v

    @field_validator("kp_bounds", "ki_bounds", "kd_bounds")
    @classmethod
    def _ok(cls, v: tuple[float, float], info: Any) -> tuple[float, float]:
        if v[0] <= 0.0:
            raise ValueError(f"{info.field_name} lower bound must be > 0 (searched in log)")
        return _range(info.field_name, v)


class Scenario(Strict):
    """One simulated test: a reference step, with optional noise and plant change."""

    name: str = Field(pattern=r"^[A-Za-z0-9_]+$", description="scenario name")
    amplitude: float = Field(1.0, description="reference step [sensor V] (unit step = 1)")
    force: Force | None = Field(None, description="step as a force (overrides amplitude)")
    fraction: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description="step as a fraction of the bench's reference force, min(sensor range, "
        "A_p x relief pressure) (overrides amplitude and force)",
    )
    noise: Quantity("N", nonneg=True) = Field(  # type: ignore[valid-type]
        0.0, description="force-sensor noise std"
    )
    noise_fraction: float | None = Field(
        None,
        ge=0.0,
        lt=1.0,
        description="force-sensor noise std as a fraction of the reference force (overrides noise)",
    )
    change_at: Duration | None = Field(None, description="time of a plant change")
    change_gain: float = Field(
        1.0, gt=0.0, description="plant gain factor after the change (a flow-gain K_q change)"
    )
    after: float | None = Field(None, description="reference after change_at [V] (default same)")


def default_scenarios(duration: float) -> tuple[Scenario, ...]:
    """Unit step (1 V), three force levels (20, 50, 80 % of the bench's reference force), a
    halved plant gain half-way, sensor noise (0.1 % of the reference force).

    Parameters
    ----------
    duration : float
        Simulated time per scenario [s]; the plant change happens at half of it.

    Returns
    -------
    tuple of Scenario
    """
    return (
        defaults(Scenario, name="unit_step"),
        defaults(Scenario, name="force_20pct", fraction=0.2),
        defaults(Scenario, name="force_50pct", fraction=0.5),
        defaults(Scenario, name="force_80pct", fraction=0.8),
        defaults(Scenario, name="plant_change", change_at=duration / 2, change_gain=0.5, after=2.0),
        defaults(Scenario, name="noise", noise_fraction=1e-3),
    )


class RobustnessSettings(Strict):
    """``stages.tune.robustness``: the Monte Carlo over plant-parameter spreads."""

    draws: int = Field(
        1000,
        ge=2,
        description="number of random plants (1000: the p5/p95 estimates then lie within "
        "about +/-1.4 percentile points, 95 % confidence)",
    )
    distribution: Literal["normal", "uniform"] = Field(
        "normal", description="normal (truncated at 3 sigma) or uniform factors"
    )
    spreads: dict[str, float] = Field(
        default_factory=lambda: {"K_q": 0.1, "omega_r": 0.2, "omega_h": 0.1, "xi_h": 0.2},
        description="LinearModel parameter -> relative std (normal) or half-width (uniform)",
    )
    scenario: str | None = Field(
        None, description="tuning scenario whose reference is used (default: the first)"
    )
    draw: Literal["auto", "covariance", "spreads"] = Field(
        "auto",
        description="plants from the identified parameters' covariance only, from the fixed "
        "spreads only, or auto: the union of what is known -- the spreads, the covariance "
        "and the model error the identify audit measured, each when there is one",
    )
    unvalidated_spread: float = Field(
        0.2,
        ge=0.0,
        lt=1.0 / TRUNCATE,
        description="relative spread of omega_h, xi_h and tau_v when the loop crosses over "
        "above the band the identification validated (auto only; hydrocli's choice: 20 %)",
    )
    covariance_scale: float = Field(
        1.0,
        gt=0.0,
        description="multiplier on the identified standard errors (they understate the "
        "uncertainty when the residuals are not white)",
    )

    @field_validator("spreads")
    @classmethod
    def _known(cls, v: dict[str, float]) -> dict[str, float]:
        if not v:
            raise ValueError("give at least one parameter spread, e.g. {K_q: 0.1}")
        for name, s in v.items():
            if name not in PARAMETERS:
                raise ValueError(f"unknown parameter {name!r} (known: {', '.join(PARAMETERS)})")
            if not (0.0 <= s < 1.0):
                raise ValueError(f"spread of {name} must be in [0, 1), got {s}")
        return v

    @model_validator(mode="after")
    def _positive(self) -> RobustnessSettings:
        if self.distribution == "normal":
            for name, s in self.spreads.items():
                if s * TRUNCATE >= 1.0:
                    raise ValueError(
                        f"spreads.{name}: a normal spread must be < "
                        f"{1 / TRUNCATE:.3f} so the parameter stays positive"
                    )
        return self


class LoopLimits(Strict):
    """``stages.tune.limits``: what every tuned loop must meet (tune's checks).

    Each controller, in every scenario, on the plant tune designed on and, in a simulated run,
    on the bench's linearisation at each scenario's load: settle within
    ``settling_time_max``, keep ``gain_margin_min`` and ``phase_margin_min`` (a BP-PID at the
    gains it starts and ends each scenario with), and no more sensor-noise gain and peak
    effort than the optimised PID is held to (``optimiser.noise_gain_max``, ``effort_max``).
    """

    settling_time_max: Duration | None = Field(
        None,
        description="longest settling time allowed (default: settling_periods x the bench's "
        "slower of the hydraulic natural period 2 pi / omega_h and the spool's 2 pi tau_v)",
    )
    settling_periods: float = Field(
        10.0,
        gt=0.0,
        description="default settling_time_max in periods of the bench's slowest loop "
        "dynamics, the load resonance or the spool (10: a loop crossing over near half of "
        "it with 30-60 deg of phase margin settles in 3-6 of them; 10 leaves room for the "
        "integral tail, not for a loop 4x slower)",
    )
    gain_margin_min: float = Field(
        6.0, ge=0.0, description="least gain margin [dB] (6: the gain may double)"
    )
    phase_margin_min: float = Field(
        30.0, ge=0.0, lt=90.0, description="least phase margin [deg] (30: the textbook floor)"
    )
    noise_band_sigmas: float = Field(
        5.0,
        gt=0.0,
        description="settling band in a scenario with noise: max(2 %, this x the output's "
        "measured noise std / step), so that noise alone does not cross it (5: 6e-7 per "
        "sample for Gaussian noise; 4 was crossed by noise alone on a shipped bench)",
    )


class Params(StageConfig):
    """Manifest keys of the ``tune`` stage."""

    model: Literal["identified", "nominal"] = Field(
        "identified", description="plant: the identify artefact's model, or the bench's physics"
    )
    controllers: list[Literal["pid", "optimised", "bppid"]] = Field(
        ["pid", "optimised", "bppid"], min_length=1, description="controllers to compare"
    )
    pid: PIDGains | None = Field(None, description="fixed PID gains (default: controller:)")
    sample_time: Duration | None = Field(None, description="default controller.sample_time")
    computation_delay: Literal[0, 1] = Field(
        0,
        description="samples between a measurement and the output computed from it (every "
        "controller; the bench simulator runs the same delay)",
    )
    duration: Duration = Field(1.0, description="simulated time per scenario")
    bppid: BPPIDSettings = Field(defaults(BPPIDSettings), description="the BP-PID controller")
    optimiser: OptimiserSettings = Field(
        defaults(OptimiserSettings), description="the optimised PID's gain search"
    )
    robustness: RobustnessSettings | None = Field(
        None,
        description="Monte Carlo over plant-parameter spreads: settling-time and "
        "overshoot distributions per controller (runs on the --executor)",
    )
    limits: LoopLimits = Field(
        defaults(LoopLimits), description="settling time, margins and noise band every loop keeps"
    )
    scenarios: tuple[Scenario, ...] = Field(
        default_scenarios(1.0),
        min_length=1,
        description="default: unit_step (1 V), force_20pct/50pct/80pct (of the bench's "
        "reference force), plant_change (at duration/2), noise (0.1 % of it)",
    )

    @field_validator("scenarios")
    @classmethod
    def _scenarios(cls, v: tuple[Scenario, ...], info: Any) -> tuple[Scenario, ...]:
        names = [s.name for s in v]
        if len(set(names)) != len(names):
            raise ValueError(f"scenario names must be unique, got {names}")
        duration = info.data.get("duration")
        for s in v:
            if duration is not None and s.change_at is not None and s.change_at >= duration:
                raise ValueError(
                    f"scenario {s.name}: change_at ({s.change_at:g} s) must be "
                    f"< duration ({duration:g} s)"
                )
        return v

    @model_validator(mode="after")
    def _defaults(self) -> Params:
        if "scenarios" not in self.model_fields_set:  # defaults follow the duration
            object.__setattr__(self, "scenarios", default_scenarios(self.duration))
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers listed twice: {self.controllers}")
        rob, names = self.robustness, [s.name for s in self.scenarios]
        if rob is not None and rob.scenario is not None and rob.scenario not in names:
            raise ValueError(
                f"robustness.scenario {rob.scenario!r} is not a scenario "
                f"(scenarios: {', '.join(names)})"
            )
        return self

    def array_sizes(self, sample_time: float) -> dict[str, tuple[float, str]]:
        """Every scenario's record, and every Monte Carlo draw's, simulated in one batch.

        Parameters
        ----------
        sample_time : float
            The manifest's controller sample time (used unless ``sample_time`` is set) [s].

        Returns
        -------
        dict of str to (float, str)
        """
        samples = self.duration / (self.sample_time or sample_time) + 1
        out = {"scenarios": (len(self.scenarios) * samples, "scenarios x samples per scenario")}
        if self.robustness is not None:
            out["robustness.draws"] = (
                self.robustness.draws * samples,
                "draws x samples per scenario: a serial run simulates them in one batch",
            )
        return out
