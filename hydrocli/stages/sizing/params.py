"""The ``sizing`` stage's manifest keys (pydantic only: the CLI and ``validate`` load this)."""

from __future__ import annotations

from pydantic import Field, model_validator

from hydrocli.manifest import StageConfig, Strict, defaults
from hydrocli.units import Force, Frequency, Length, Pressure, Speed, Voltage

__all__ = ["Requirements", "Params", "REQUIRES"]


class Requirements(Strict):
    """What the bench must achieve, and the design rules the sizing applies (SI units).

    The first four are the requirements proper; left out, each is what the bench section
    implies (:func:`resolve`).  The rest are design rules with their textbook defaults.
    """

    max_load: Force | None = Field(
        None, description="largest force the bench must apply (default: bench.sensor.range)"
    )
    rated_pressure: Pressure | None = Field(
        None, description="rated system pressure p_s (default: bench.relief.pressure)"
    )
    stroke: Length | None = Field(
        None, description="stroke each side of centre (default: bench.cylinder.stroke)"
    )
    max_piston_speed: Speed | None = Field(
        None,
        description="largest piston speed under the max load (default: the pump's delivered "
        "flow / A_p at no load, what the power unit was chosen to move: the valve is checked "
        "against it with the whole supply across it, the pump not against itself)",
    )
    force_bandwidth: Frequency | None = Field(
        None,
        description="highest frequency of the force signal the bench must follow (e.g. a "
        "fatigue test's); null: none required, sizing reports what the valve allows",
    )
    load_pressure_ratio: float = Field(2 / 3, gt=0, lt=1, description="design limit p_L / p_s")
    volumetric_efficiency: float = Field(0.92, gt=0, le=1, description="pump eta_v")
    mechanical_efficiency: float = Field(0.90, gt=0, le=1, description="pump eta_m")
    pressure_line_velocity: Speed = Field(4.0, description="allowed mean velocity, pressure line")
    return_line_velocity: Speed = Field(2.0, description="allowed mean velocity, return line")
    suction_line_velocity: Speed = Field(1.0, description="allowed mean velocity, suction line")
    pipe_tensile_strength: Pressure = Field(410e6, description="pipe material strength (steel 20)")
    pipe_safety_factor: float = Field(6.0, gt=1, description="on tensile strength (Barlow)")
    pipe_inner_diameter: Length | None = Field(
        None, description="inner diameter of the pipe chosen, or null (computed)"
    )
    pipe_wall: Length | None = Field(None, description="wall of the chosen pipe, or null")
    sensor_output_range: Voltage = Field(10.0, description="sensor output span at full range")
    amplifier_input_range: Voltage | None = Field(
        None,
        description="amplifier input span for max current (default: its supply voltage)",
    )
    rod_ratio: float = Field(0.56, gt=0, lt=1, description="d/D used when choosing an ISO pair")


class Params(StageConfig):
    """Manifest keys of the ``sizing`` stage."""

    requirements: Requirements = Field(
        defaults(Requirements), description="what the bench must achieve and the design rules"
    )

    @model_validator(mode="after")
    def _pipe_pair(self) -> Params:
        r = self.requirements
        if (r.pipe_inner_diameter is None) != (r.pipe_wall is None):
            raise ValueError("give both pipe_inner_diameter and pipe_wall, or neither")
        return self


REQUIRES: tuple[str, ...] = ()
