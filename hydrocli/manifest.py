"""The YAML experiment manifest: load safely, validate once, SI inside.

A manifest names the experiment, its seed and output folder, the bench's physical parameters,
the controller that closes the loop in the simulated stages, an ``artefacts`` table
(name -> path inside the output folder) and, per stage, its parameters plus which artefacts it
reads and writes (like a DVC stage's deps/outs).  Every problem is a one-line
:class:`~hydrocli.errors.ManifestError` naming the file, the key path and what is expected.

This module holds schemas only and imports no stage: the stage sections are validated against
a :class:`StageRegistry`: one passed to :func:`load`, else the one :func:`use_stages` was given
(:mod:`hydrocli.stages.params` gives itself when imported).
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hydrocli.errors import ManifestError
from hydrocli.manifest_checks import (
    ARRAY_BUDGET_BYTES,
    MAX_ARRAY_VALUES,
    MAX_SAMPLES,
    RESERVED_SUFFIXES,
    check_array_sizes,
    check_artefacts,
    check_record_lengths,
    check_required_inputs,
    execution_order,
)
from hydrocli.manifest_yaml import (
    key_at,
    load_yaml,
    read_bounded,
    validation_error,
)
from hydrocli.units import (
    AngularSpeed,
    Current,
    Damping,
    Displacement,
    Duration,
    Flow,
    FlowPressureCoeff,
    Force,
    Length,
    Mass,
    Pressure,
    Quantity,
    Stiffness,
    Voltage,
    Volume,
)

__all__ = [
    "Strict",
    "defaults",
    "Cylinder",
    "Fluid",
    "Load",
    "Valve",
    "Amplifier",
    "Sensor",
    "Pump",
    "Relief",
    "Lines",
    "Bench",
    "ControllerDesign",
    "ControllerConfig",
    "StageConfig",
    "ExecutorSettings",
    "ManifestModel",
    "Manifest",
    "StageRegistry",
    "use_stages",
    "builtin_path",
    "resolve_path",
    "load",
    "json_schema",
    "MAX_SAMPLES",
    "ARRAY_BUDGET_BYTES",
    "MAX_ARRAY_VALUES",
    "RESERVED_SUFFIXES",
]

#: Largest seed: numpy's SeedSequence takes any non-negative int, the artefact stores an int64.
SEED_MAX = 2**63 - 1


class Strict(BaseModel):
    """Base for every manifest section: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, defer_build=True)

    @classmethod
    def model_json_schema(cls, *args: Any, **kwargs: Any) -> dict[str, Any]:
        """Pydantic's JSON Schema of the section, its defaults shown.

        Parameters
        ----------
        *args, **kwargs
            As :meth:`pydantic.BaseModel.model_json_schema`.
        """
        _build_all(Strict)  # a default made by defaults() is shown by its class's serialiser
        return super().model_json_schema(*args, **kwargs)


_S = TypeVar("_S", bound=BaseModel)


def defaults(section: type[_S], **keys: Any) -> _S:
    """A section with the given keys (as validated) and every other at its default, made
    without validation: ``section(**keys)``, with the same fields set.

    For the schemas' defaults (``Bench.cylinder``, the bench stage's default profile): pydantic
    never validates a default, and a test checks each against validation, so the section's schema
    is built only when first used (``defer_build``): importing the schemas builds none.

    Parameters
    ----------
    section : type
        A :class:`Strict` model.
    **keys
        Values of its keys, as validated.
    """
    return section.model_construct(**keys)


# --------------------------------------------------------------------------- bench
class Cylinder(Strict):
    """Double-rod (symmetric) cylinder."""

    bore: Length | None = Field(0.063, description="piston diameter D (null: sizing chooses)")
    rod: Length | None = Field(0.035, description="rod diameter d (null: sizing chooses)")
    stroke: Length = Field(0.1, description="stroke each side of centre (the paper's +/-100 mm)")
    line_volume: Volume = Field(1.13e-4, description="valve-to-chamber line volume per side")
    cross_leakage: Quantity("m^3/s/Pa", nonneg=True) = Field(  # type: ignore[valid-type]
        1e-13, description="cross-piston leakage coefficient C_tp"
    )
    rated_pressure: Pressure | None = Field(
        None,
        description="highest working pressure on the cylinder's data sheet (null: the relief "
        "setting, the pressure the bench is built for)",
    )

    @model_validator(mode="after")
    def _rod_smaller_than_bore(self) -> Cylinder:
        if (self.bore is None) != (self.rod is None):
            raise ValueError("give both bore and rod, or set both to null for sizing to choose")
        if self.rod is not None and self.bore is not None and self.rod >= self.bore:
            raise ValueError(f"rod ({self.rod} m) must be smaller than bore ({self.bore} m)")
        return self


class Fluid(Strict):
    """The hydraulic oil."""

    bulk_modulus: Pressure = Field(3.0e8, description="effective bulk modulus beta_e (with hose)")
    density: Quantity("kg/m^3") = Field(870.0, description="oil density")  # type: ignore[valid-type]


class Load(Strict):
    """The mechanical load driven by the rod (mass, damping, spring)."""

    mass: Mass = Field(159.0, description="moving mass m_t")
    damping: Damping = Field(1.55e4, description="viscous damping B_p")
    stiffness: Stiffness = Field(1.0e6, description="load spring stiffness K")


class Valve(Strict):
    """Critically-centred 4-way servo valve."""

    model: str = Field("4WSE2EM6-2X", description="type designation (for the report)")
    rated_flow: Flow = Field(20 / 60000, description="rated flow Q_n at the rated drop")
    rated_pressure_drop: Pressure = Field(7.0e6, description="valve drop for Q_n (both edges)")
    rated_current: Current = Field(0.81, description="current for full opening")
    time_constant: Quantity("s", nonneg=True) = Field(  # type: ignore[valid-type]
        2e-3, description="spool first-order time constant (0 = pure gain)"
    )
    null_leakage: Quantity("m^3/s/Pa", nonneg=True) = Field(  # type: ignore[valid-type]
        2e-13, description="laminar null leakage per metering edge"
    )
    transition_pressure: Pressure = Field(1e5, description="laminar/turbulent regularisation")


class Amplifier(Strict):
    """The servo amplifier: controller voltage in, valve current out."""

    model: str = Field("NB2000", description="type designation (for the report)")
    gain: Quantity("A/V") = Field(33.75e-3, description="servo amplifier gain K_a")  # type: ignore[valid-type]
    max_current: Current = Field(0.81, description="output current limit")
    supply_voltage: Voltage = Field(24.0, description="supply voltage")


class Sensor(Strict):
    """The force sensor: force in, voltage out."""

    gain: Quantity("V/N") = Field(1e-3, description="force sensor gain K_fF")  # type: ignore[valid-type]
    range: Force = Field(1.0e4, description="force range")
    noise: Quantity("N", nonneg=True) = Field(0.0, description="measurement noise std")  # type: ignore[valid-type]


class Pump(Strict):
    """The fixed-displacement pump and its motor."""

    model: str = Field("CBGF1018", description="type designation (for the report)")
    displacement: Displacement = Field(18e-6 / 6.283185307179586, description="per revolution")
    motor_speed: AngularSpeed = Field(1440 * 6.283185307179586 / 60, description="motor speed")
    motor_power: Quantity("W") = Field(5500.0, description="motor rating")  # type: ignore[valid-type]
    leakage: FlowPressureCoeff = Field(5.76e-12, description="volumetric loss coefficient")


class Relief(Strict):
    """The relief valve that sets the supply pressure."""

    model: str = Field("DBDS6G10/200", description="type designation (for the report)")
    pressure: Pressure = Field(6.0e6, description="cracking (set) pressure = nominal supply")
    override: FlowPressureCoeff = Field(1e-9, description="flow per Pa above cracking")
    rated_flow: Flow = Field(30 / 60000, description="rated flow")
    max_pressure: Pressure = Field(20e6, description="highest settable pressure")

    @model_validator(mode="after")
    def _setting_within_range(self) -> Relief:
        if self.pressure > self.max_pressure:
            raise ValueError(
                f"pressure {self.pressure / 1e6:.4g} MPa is above the valve's own "
                f"max_pressure {self.max_pressure / 1e6:.4g} MPa"
            )
        return self


class Lines(Strict):
    """The supply node and the supply/return line losses."""

    supply_volume: Volume = Field(5e-4, description="pump-to-valve volume")
    supply_bulk_modulus: Pressure = Field(3.0e8, description="bulk modulus of the supply node")
    supply_loss: Quantity("Pa*s^2/m^6", nonneg=True) = Field(  # type: ignore[valid-type]
        2.7e12, description="supply line loss dp = k q^2"
    )
    return_loss: Quantity("Pa*s^2/m^6", nonneg=True) = Field(  # type: ignore[valid-type]
        9e11, description="return line loss dp = k q^2"
    )


class Bench(Strict):
    """The bench's physical parameters (defaults: the set of docs/plant-parameters.md)."""

    cylinder: Cylinder = Field(defaults(Cylinder), description="the actuator")
    fluid: Fluid = Field(defaults(Fluid), description="the hydraulic oil")
    load: Load = Field(defaults(Load), description="the mechanical load on the rod")
    valve: Valve = Field(defaults(Valve), description="the servo valve")
    amplifier: Amplifier = Field(defaults(Amplifier), description="the servo amplifier")
    sensor: Sensor = Field(defaults(Sensor), description="the force sensor")
    pump: Pump = Field(defaults(Pump), description="the pump and its motor")
    relief: Relief = Field(
        defaults(Relief), description="the relief valve that sets the supply pressure"
    )
    lines: Lines = Field(defaults(Lines), description="the supply and return lines")

    @model_validator(mode="after")
    def _relief_within_cylinder_rating(self) -> Bench:
        rated = self.cylinder.rated_pressure
        if rated is not None and self.relief.pressure > rated:
            raise ValueError(
                f"relief.pressure {self.relief.pressure / 1e6:.4g} MPa is above "
                f"cylinder.rated_pressure {rated / 1e6:.4g} MPa"
            )
        return self


class ControllerDesign(Strict):
    """How the study's PID is designed from the bench, and what a manifest PID must meet.

    Without gains in the ``controller`` section the PID is designed on the bench's
    linearisation at the operating point (:mod:`hydrocli.control.margin_design`): the largest
    integral gain whose sampled loop keeps these margins, within the command and noise limits.
    Gains given in the manifest are checked on the same linearisation before any stage
    simulates with them, against the ``accept_*`` margins.
    """

    phase_margin: float = Field(50.0, gt=0.0, lt=90.0, description="designed phase margin [deg]")
    gain_margin: float = Field(8.0, gt=0.0, le=40.0, description="designed gain margin [dB]")
    noise_gain_max: float = Field(
        10.0,
        gt=0.0,
        description="largest controller gain at the Nyquist frequency |C(z=-1)| [V/V] (sensor "
        "noise near Nyquist reaches the valve amplified by it)",
    )
    accept_phase_margin: float = Field(
        20.0, ge=0.0, lt=90.0, description="least phase margin of a manifest PID [deg]"
    )
    accept_gain_margin: float = Field(
        6.0, ge=0.0, le=40.0, description="least gain margin of a manifest PID [dB]"
    )


class ControllerConfig(Strict):
    """Discrete incremental PID (paper Eq. 19) that closes the loop in simulated stages.

    Gains act on the sensor-volt error; the output is the amplifier input voltage.
    ``ki`` and ``kd`` are per-sample gains of the incremental form, as in the paper.  Without
    gains (the default) the PID is designed from the bench (``design``); the output limit
    actually used is the valve's effective command limit, ``min(output_limit, min(i_max,
    i_n) / K_a)``: beyond it the amplifier's current limit or the spool's full opening holds.
    """

    kp: float | None = Field(
        None, ge=0.0, description="proportional gain [V/V] (null: designed from the bench)"
    )
    ki: float | None = Field(
        None, ge=0.0, description="integral gain per sample [V/V] (null: designed)"
    )
    kd: float | None = Field(
        None, ge=0.0, description="derivative gain per sample [V/V] (null: designed)"
    )
    sample_time: Duration = Field(1e-3, description="controller sample time")
    output_limit: Voltage | None = Field(
        None,
        description="+/- limit on the controller output (null: the valve's effective command "
        "limit min(i_max, i_n) / K_a)",
    )
    derivative_filter: Quantity("s", nonneg=True) = Field(  # type: ignore[valid-type]
        0.0, description="first-order filter time constant on the derivative (0 = none)"
    )
    design: ControllerDesign = Field(
        defaults(ControllerDesign), description="margins of the bench-derived design and checks"
    )

    @model_validator(mode="after")
    def _all_gains_or_none(self) -> ControllerConfig:
        given = [k for k in ("kp", "ki", "kd") if getattr(self, k) is not None]
        if given and len(given) != 3:
            raise ValueError(
                "give kp, ki and kd together, or none of them for a PID designed from the bench"
            )
        return self

    @property
    def designed(self) -> bool:
        """No gains given: the PID is designed from the bench."""
        return self.kp is None


# --------------------------------------------------------------------------- stages
class StageConfig(Strict):
    """Common keys of every stage: the artefacts it reads and the one it writes."""

    reads: list[str] = Field(default_factory=list, description="artefact names read")
    writes: str | None = Field(None, description="artefact name written (default: stage name)")

    def array_sizes(self, sample_time: float) -> dict[str, tuple[float, str]]:
        """The largest arrays the stage would allocate from products of its keys: dotted
        key -> (values in that array, what it is).

        Validation refuses any over :data:`MAX_ARRAY_VALUES`; a stage whose arrays multiply
        counts overrides this (a bare count is checked without it).

        Parameters
        ----------
        sample_time : float
            The manifest's controller sample time [s].
        """
        return {}

    def external_files(self) -> list[str]:
        """Files outside the output folder the stage reads, relative to the manifest's folder
        (their digests count in the up-to-date check); a stage that imports files overrides it.
        """
        return []


class ExecutorSettings(Strict):
    """Where batch simulations run (see :mod:`hydrocli.executors`); the CLI's ``--executor`` /
    ``--scheduler`` override it.  Never part of a stage's parameters: the artefact is the same
    whichever executor made it."""

    kind: Literal["serial", "processes", "dask"] = Field(
        "serial", description="serial (this process), processes (local cores) or dask"
    )
    scheduler: str | None = Field(
        None,
        pattern=r"^([a-z][a-z0-9+]*://\S+|[^\s:/]+:\d+)$",
        description="Dask scheduler address, e.g. tcp://host:8786 (kind dask)",
    )
    workers: int | None = Field(None, ge=1, description="worker processes (default: all cores)")
    threads: int | None = Field(
        None, ge=1, description="numba threads per batch (default: 1 on workers, all if serial)"
    )
    batch_size: int | None = Field(None, ge=1, description="scenarios per batch (default: auto)")
    retries: int = Field(2, ge=0, description="resubmissions of a batch whose worker was lost")
    timeout: Duration = Field(10.0, description="how long to wait for the Dask scheduler")

    @model_validator(mode="after")
    def _dask_needs_scheduler(self) -> ExecutorSettings:
        if self.kind == "dask" and not self.scheduler:
            raise ValueError(
                "kind dask needs a scheduler address (scheduler: tcp://host:8786, "
                "or --scheduler on the command line)"
            )
        return self


class ManifestModel(Strict):
    """The manifest file's top level, as validated (stages checked separately)."""

    experiment: str = Field(
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$",
        description="experiment name (letters, digits, _ . -): the default output folder",
    )
    description: str = Field("", description="free text shown in the report")
    seed: int = Field(
        0, ge=0, le=SEED_MAX, description="random seed, 0 .. 2**63-1 (stored as an int64)"
    )
    output: str | None = Field(None, description="output folder, relative to the manifest")
    reference: Literal["paper"] | None = Field(
        None,
        description="published study to compare this run with in the report (paper: Fang, "
        "Wang & Zhang 2024); absent: the report covers this bench only",
    )
    bench: Bench = Field(defaults(Bench), description="the bench hardware")
    operating_pressure: Literal["sweep"] | Pressure = Field(
        "sweep",
        description="supply pressure (settled gauge pressure, valve closed) at which datagen, "
        "identify, tune and bench run: sweep (the pressure sweep's chosen pressure, when the "
        "manifest has that stage; else bench.relief.pressure) or a pressure (pinned); each "
        "of those stages records the value and its source",
    )
    controller: ControllerConfig = Field(
        defaults(ControllerConfig),
        description="the PID of the simulated loop (without gains: designed from the bench)",
    )
    executor: ExecutorSettings = Field(
        defaults(ExecutorSettings),
        description="where batch simulations run (see `hydrocli.executors`); the CLI's "
        "`--executor` / `--scheduler` override it; never part of a stage's parameters",
    )
    artefacts: dict[str, str] = Field(
        default_factory=dict, description="artefact name -> path relative to the output folder"
    )
    stages: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="the stages to run and their parameters"
    )


@dataclass(frozen=True)
class Manifest:
    """A loaded, validated manifest.

    Parameters
    ----------
    path : pathlib.Path
        The manifest file.
    model : ManifestModel
        Its validated top level.
    stages : dict of str to StageConfig
        Stage name -> its validated ``Params``, in execution order.
    output_dir : pathlib.Path
        Where the artefacts go.
    builtin : bool, optional
        Whether it is one of the packaged manifests (``paper``, ``quick``).
    lines : dict, optional
        Key path -> line number in the file (for error messages).
    """

    path: Path
    model: ManifestModel
    stages: dict[str, StageConfig]  # in execution order
    output_dir: Path
    builtin: bool = False
    lines: dict[tuple[str, ...], int] = field(default_factory=dict, compare=False, repr=False)

    @property
    def experiment(self) -> str:
        """The experiment name."""
        return self.model.experiment

    @property
    def seed(self) -> int:
        """The random seed every stage's generators derive from."""
        return self.model.seed

    @property
    def bench(self) -> Bench:
        """The bench section (SI units)."""
        return self.model.bench

    @property
    def controller(self) -> ControllerConfig:
        """The controller section."""
        return self.model.controller

    def writes(self, stage: str) -> str:
        """Name of the artefact ``stage`` writes (default: the stage name).

        Parameters
        ----------
        stage : str
            Stage name.
        """
        return self.stages[stage].writes or stage

    def artefact_path(self, name: str) -> Path:
        """Path of the artefact called ``name``.

        Parameters
        ----------
        name : str
            Artefact name.
        """
        return self.output_dir / self.model.artefacts[name]

    def producer(self, artefact: str) -> str:
        """The stage that writes the artefact ``artefact`` (KeyError if none does).

        Parameters
        ----------
        artefact : str
            Artefact name.
        """
        for name in self.stages:
            if self.writes(name) == artefact:
                return name
        raise KeyError(artefact)

    def with_output(self, output: Path) -> Manifest:
        """The same manifest writing to another output folder (``--output``).

        Parameters
        ----------
        output : pathlib.Path
            The output folder.
        """
        return Manifest(self.path, self.model, self.stages, output, self.builtin, self.lines)


# --------------------------------------------------------------------------- stage registry
class StageRegistry(Protocol):
    """What validating the ``stages:`` section needs to know (:mod:`hydrocli.stages` is one).

    Attributes
    ----------
    NAMES : tuple of str
        The known stages, in canonical order (it breaks ties in the execution order).
    OPERATING_STAGES : tuple of str
        Stages that run at the study's operating point (``operating_pressure``).
    OPERATING_SOURCE : str
        The stage whose chosen pressure ``operating_pressure: sweep`` takes; the operating
        stages read its artefact implicitly.
    """

    NAMES: tuple[str, ...]
    #: stages that run at the study's operating point, and the stage that chooses it
    OPERATING_STAGES: tuple[str, ...]
    OPERATING_SOURCE: str

    def params_class(self, name: str) -> type[StageConfig]:
        """The pydantic model of a stage's manifest keys.

        Parameters
        ----------
        name : str
            A name in :attr:`NAMES`.
        """
        ...

    def required_inputs(self, name: str) -> tuple[str, ...]:
        """Stages whose artefacts ``name`` must read.

        Parameters
        ----------
        name : str
            A name in :attr:`NAMES`.
        """
        ...


_REGISTRY: list[StageRegistry] = []


def use_stages(registry: StageRegistry) -> None:
    """Make ``registry`` the default for :func:`load` and :func:`json_schema`.

    :mod:`hydrocli.stages.params` gives itself when imported: the stages sit above this module
    (their manifest keys import it), so it never imports them.

    Parameters
    ----------
    registry : StageRegistry
        The known stages.
    """
    _REGISTRY[:] = [registry]


def _stages(registry: StageRegistry | None) -> StageRegistry:
    if registry is not None:
        return registry
    if not _REGISTRY:
        raise RuntimeError("no stage registry: import hydrocli.stages.params, or pass stages=")
    return _REGISTRY[0]


# --------------------------------------------------------------------------- loading
#: Packaged manifests: the paper's study, its quick variant, the paper's bench with bench-derived
#: experiments (paper-derived), and six benches of other sizes.
BUILTIN = {
    "paper",
    "paper-derived",
    "quick",
    "small",
    "large",
    "low-pressure",
    "stiff-load",
    "soft-load",
    "slow-valve",
}


def builtin_path(name: str) -> Path:
    """The packaged manifest ``name`` (one of :data:`BUILTIN`).

    Parameters
    ----------
    name : str
        Built-in manifest name.
    """
    res = importlib.resources.files("hydrocli") / "experiments" / f"{name}.yaml"
    return Path(str(res))


def resolve_path(arg: str | Path | None) -> tuple[Path, bool]:
    """Map a CLI argument to ``(manifest file, whether packaged)``; ``None`` is ``paper``, and a
    built-in name that is not a file is the packaged manifest.

    Parameters
    ----------
    arg : str or pathlib.Path or None
        The CLI's manifest argument.
    """
    if arg is None:
        return builtin_path("paper"), True
    p = Path(arg)
    if not p.exists() and str(arg) in BUILTIN:
        return builtin_path(str(arg)), True
    return p, False


def load(arg: str | Path | None = None, stages: StageRegistry | None = None) -> Manifest:
    """Load and validate a manifest (ManifestError naming file, key and what is expected).

    Parameters
    ----------
    arg : str or Path, optional
        Path to a YAML manifest, or ``"paper"`` / ``"quick"`` / ``None`` for a built-in one.
    stages : StageRegistry, optional
        The known stages (default: the one given to :func:`use_stages`).
    """
    registry = _stages(stages)
    path, builtin = resolve_path(arg)
    text = read_bounded(path)
    data, lines = load_yaml(path, text)
    if not isinstance(data, dict):
        raise ManifestError(path, "", "expected a mapping at the top level (experiment:, ...)")
    try:
        model = ManifestModel.model_validate(data)
    except ValidationError as exc:
        raise validation_error(path, exc, lines, ManifestModel) from None
    configs = _validate_stages(path, model, lines, registry)
    base = Path.cwd() if builtin else path.parent
    out = base / model.output if model.output else Path.cwd() / "results" / model.experiment
    return Manifest(path, model, configs, out, builtin, lines)


def _validate_stages(
    path: Path, model: ManifestModel, lines: dict, registry: StageRegistry
) -> dict[str, StageConfig]:
    configs: dict[str, StageConfig] = {}
    for name, raw in model.stages.items():
        if name not in registry.NAMES:
            raise ManifestError(
                path,
                key_at(lines, "stages", name),
                f"unknown stage (known: {', '.join(registry.NAMES)})",
            )
        params = registry.params_class(name)
        try:
            configs[name] = params.model_validate(raw or {})
        except ValidationError as exc:
            raise validation_error(path, exc, lines, params, ("stages", name)) from None
    check_artefacts(path, model.artefacts, configs, lines)
    configs = _operating_reads(model, configs, registry)
    check_record_lengths(path, model.controller.sample_time, configs, lines)
    check_array_sizes(path, model.controller.sample_time, configs, lines)
    order = execution_order(path, configs, lines, registry.NAMES)
    check_required_inputs(path, configs, order, lines, registry.required_inputs)
    return {n: configs[n] for n in order}


def _operating_reads(
    model: ManifestModel, configs: dict[str, StageConfig], registry: StageRegistry
) -> dict[str, StageConfig]:
    """Under ``operating_pressure: sweep`` the operating stages read the sweep's artefact."""
    source = getattr(registry, "OPERATING_SOURCE", None)
    if model.operating_pressure != "sweep" or source not in configs:
        return configs
    art = configs[source].writes or source
    out = dict(configs)
    for name in getattr(registry, "OPERATING_STAGES", ()):
        cfg = configs.get(name)
        if cfg is not None and art not in cfg.reads:
            out[name] = cfg.model_copy(update={"reads": [*cfg.reads, art]})
    return out


def json_schema(stages: StageRegistry | None = None) -> dict[str, Any]:
    """The manifest's JSON Schema, with each known stage's parameters spelled out.

    Parameters
    ----------
    stages : StageRegistry, optional
        The known stages (default: the one given to :func:`use_stages`).
    """
    registry = _stages(stages)
    params = {n: registry.params_class(n) for n in registry.NAMES}
    schema = ManifestModel.model_json_schema()
    props = {n: p.model_json_schema() for n, p in params.items()}
    schema["properties"]["stages"] = {
        "type": "object",
        "description": "per stage: its parameters and the artefacts it reads and writes",
        "properties": props,
        "additionalProperties": False,
    }
    return schema


def _build_all(base: type[BaseModel]) -> None:
    """Build the schema of every subclass of ``base`` not built yet (:func:`defaults` makes
    instances of classes that may never have been used)."""
    for cls in base.__subclasses__():
        if not cls.__pydantic_complete__:
            cls.model_rebuild()
        _build_all(cls)
