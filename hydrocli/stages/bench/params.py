"""The ``bench`` stage's manifest keys (pydantic only: the CLI and ``validate`` load this)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from hydrocli.daq.limits import watchdog_ms
from hydrocli.manifest import StageConfig, Strict, defaults
from hydrocli.units import Duration, Force, Pressure, Quantity

__all__ = ["REQUIRES", "Step", "DEFAULT_PROFILE", "Params"]

REQUIRES = ("tune",)


class Step(Strict):
    """One segment of the bench's force command profile: its ``force``, or its ``fraction``
    of the reference force (min(sensor range, A_p x relief pressure)), for ``duration``."""

    force: Quantity("N", nonneg=True) | None = Field(  # type: ignore[valid-type]
        None, description="force command"
    )
    fraction: float | None = Field(
        None, ge=0.0, le=1.0, description="command as a fraction of the reference force"
    )
    duration: Duration = Field(description="how long the command holds")

    @model_validator(mode="after")
    def _one_level(self) -> Step:
        if (self.force is None) == (self.fraction is None):
            raise ValueError("give the segment's force or its fraction (one of them)")
        return self


#: Default profile: rest, then 50, 20, 80 and 50 % of the bench's reference force.
DEFAULT_PROFILE = (
    defaults(Step, fraction=0.0, duration=0.1),
    defaults(Step, fraction=0.5, duration=1.5),
    defaults(Step, fraction=0.2, duration=1.0),
    defaults(Step, fraction=0.8, duration=1.0),
    defaults(Step, fraction=0.5, duration=1.0),
)


class Params(StageConfig):
    """Manifest keys of the ``bench`` stage: target, command profile and interlocks."""

    target: Literal["simulator", "serial"] = Field("simulator", description="bench target")
    port: str | None = Field(None, description="serial device, pty path or socket://host:port")
    baud: int = Field(921600, gt=0, description="serial baud rate")
    realtime: bool = Field(False, description="pace the simulator to wall-clock time")
    rate: Quantity("Hz") | None = Field(  # type: ignore[valid-type]
        None, description="loop rate; default the tuned controllers' sample rate"
    )
    profile: tuple[Step, ...] = Field(DEFAULT_PROFILE, description="force command segments")
    controllers: list[str] | None = Field(None, description="controllers to run (default all)")
    force_limit: Force | None = Field(
        None, description="interlock on |force|; default 1.05 x the force sensor's range"
    )
    overshoot_tolerance: float = Field(
        5.0,
        ge=0.0,
        description="check: the bench's first-step overshoot may differ from tune's prediction "
        "(its model, same controller, same step) by this many percentage points (5: what "
        "a linear model of the nonlinear plant keeps to on the shipped benches)",
    )
    settling_tolerance: float = Field(
        50.0,
        ge=0.0,
        description="check: the bench's first-step settling time may differ from tune's "
        "prediction by this many % of the prediction (50: where both settle, the seven "
        "shipped benches differ by 1-14 %, but for one manifest's optimised PID (239 %: the "
        "model's static gain) and stiff-load's PID (73 %: the model's dynamics); the 2 % "
        "settling time jumps by an oscillation period when an overshoot meets the band)",
    )
    iae_tolerance: float = Field(
        20.0,
        ge=0.0,
        description="check: the bench's first-step IAE may differ from tune's prediction by "
        "this many % (20: 0.4-17 % on the seven shipped benches, the sensor noise the "
        "prediction lacks included)",
    )
    noise_band_sigmas: float = Field(
        5.0,
        gt=0.0,
        description="settling band: max(2 %, this x the force reading's scatter at rest / "
        "step), so that noise alone does not cross it",
    )
    clock_rate_tolerance: float = Field(
        1.0,
        gt=0.0,
        description="check: the device's mean sample period (from its timestamps) and the rate "
        "the host's clock measures may differ from the configured ones by this many % (1: the "
        "stamps are whole microseconds, 0.5 % of a 5 kHz period)",
    )
    pressure_limit: Pressure | None = Field(
        None, description="interlock on any pressure; default 1.5 x the relief setting"
    )
    watchdog: Duration = Field(
        0.1,
        description="device watchdog: valve to 0 V without commands "
        "(whole milliseconds, 1 ms .. 65.535 s: what the protocol carries)",
    )
    sample_timeout: Duration | None = Field(
        None, description="host watchdog on missing samples; default max(250 ms, 10 periods)"
    )
    max_missed: int = Field(3, ge=0, description="most consecutive samples lost on the link")
    max_late_fraction: float = Field(
        0.5,
        ge=0,
        le=1,
        description="host-run: most valve commands that may arrive after the next sample, as "
        "a fraction of the samples so far, from the 50th on (beyond it the host cannot keep "
        "up: a fault)",
    )
    max_lost_fraction: float = Field(
        0.01, ge=0, le=1, description="most samples lost in all, as a fraction of those sent"
    )
    stuck_samples: int = Field(
        50,
        ge=0,
        description="identical force readings, while the error exceeds 2 % of the "
        "sensor range, that mean a stuck sensor (0 = no check)",
    )
    force_noise: Quantity("N", nonneg=True) | None = Field(  # type: ignore[valid-type]
        None, description="simulator force-sensor noise std; default bench.sensor.noise"
    )
    pressure_noise: Quantity("Pa", nonneg=True) = Field(  # type: ignore[valid-type]
        0.0, description="simulator pressure-sensor noise std"
    )
    valve_limit: Quantity("V") | None = Field(  # type: ignore[valid-type]
        None, description="device clamp on the valve command; default the amplifier supply"
    )
    flush_every: int = Field(200, ge=1, description="samples per recorded (flushed) block")
    loop: Literal["host", "device"] = Field(
        "host",
        description="who closes the loop: the host (any controller), or the DAQ (protocol "
        "v2: the PID or a frozen BP-PID and the profile are downloaded; an online-learning "
        "BP-PID still runs on the host); on the simulator, device runs the emulator's "
        "device loop (same compiled controller kernel, the target's own limits)",
    )
    supervisor_watchdog: Duration = Field(
        3.0,
        description="device-run: the DAQ goes safe after this long without a host frame "
        "(longer than the host stalls to ride through, shorter than the DAQ's buffer)",
    )

    @field_validator("watchdog", "supervisor_watchdog")
    @classmethod
    def _wire_watchdog(cls, v: float) -> float:
        watchdog_ms(v)  # ValueError naming the range: a manifest error (exit 2), not exit 1
        return v

    @field_validator("profile")
    @classmethod
    def _two_segments(cls, v: tuple[Step, ...]) -> tuple[Step, ...]:
        if len(v) < 2:
            raise ValueError("needs at least two segments (an initial level and a step)")
        return v
