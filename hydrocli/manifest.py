"""The YAML experiment manifest: load safely, validate once, SI inside.

A manifest names the experiment, its seed and output folder, the bench's physical parameters,
the controller that closes the loop in the simulated stages, an ``artefacts`` table
(name -> path inside the output folder) and, per stage, its parameters plus which artefacts it
reads and writes (like a DVC stage's deps/outs).  Every problem is a one-line
:class:`~hydrocli.errors.ManifestError` naming the file, the key path and what is expected.

This module holds schemas only and imports no stage: the stage sections are validated against
a :class:`StageRegistry`: one passed to :func:`load`, else the one given to :func:`use_stages`
(:mod:`hydrocli.stages` gives itself when it is imported).
"""

from __future__ import annotations

import functools
import importlib.resources
import posixpath
import re
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Literal, Protocol, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import ErrorDetails

from hydrocli.errors import ManifestError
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
    "new_list",
    "new_dict",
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
    "pattern_message",
]

#: Largest seed: numpy's SeedSequence takes any non-negative int, the artefact stores an int64.
SEED_MAX = 2**63 - 1
#: Bounds on what a manifest may ask for, so that validation and runs stay fast and in memory.
MAX_MANIFEST_BYTES = 1 << 20
MAX_YAML_NODES = 100_000  # after alias expansion
MAX_YAML_DEPTH = 40
MAX_SAMPLES = 10_000_000  # samples in one record: duration / sample time
#: The memory rule for every count and size a manifest gives: the largest array a stage would
#: allocate from them must fit in ARRAY_BUDGET_BYTES of float64 values.  A bare count (levels,
#: evaluation points, draws, neurons, seeds, ...) sizes at least one axis, so it is held to
#: MAX_ARRAY_VALUES itself; a stage states its larger products in StageConfig.array_sizes.
ARRAY_BUDGET_BYTES = 256 << 20
MAX_ARRAY_VALUES = ARRAY_BUDGET_BYTES // 8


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

        Returns
        -------
        dict
        """
        _build_all(Strict)  # a default made by defaults() is shown by its class's serialiser
        return super().model_json_schema(*args, **kwargs)


_S = TypeVar("_S", bound=BaseModel)


def new_list() -> list[Any]:
    """A new empty list: the default factory of a list key.

    A Python function, not ``list``: pydantic reads a factory's signature, and a builtin's is
    parsed from its text by the tokenizer (~0.5 ms each, and ~7 ms for the tokenizer's
    patterns the first time).

    Returns
    -------
    list
    """
    return []


def new_dict() -> dict[Any, Any]:
    """A new empty dict: the default factory of a mapping key (see :func:`new_list`).

    Returns
    -------
    dict
    """
    return {}


def defaults(section: type[_S], **keys: Any) -> _S:
    """A section with the given keys and every other at its default, made without validation.

    For the defaults of the schemas (``Bench.cylinder``, the bench stage's default profile):
    pydantic never validates a default, and the keys given are what validating them would
    give (a test checks each), so this is the object ``section(**keys)`` would be, with the
    same fields set -- but made without the section's schema, which the class then builds
    only when it is first used (``defer_build``): importing the schemas builds none of them.

    Parameters
    ----------
    section : type
        A :class:`Strict` model.
    **keys
        Values of its keys, as validated.

    Returns
    -------
    Strict
        The instance, equal to ``section(**keys)``.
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


class ControllerConfig(Strict):
    """Discrete incremental PID (paper Eq. 19) that closes the loop in simulated stages.

    Gains act on the sensor-volt error; the output is the amplifier input voltage.
    ``ki`` and ``kd`` are per-sample gains of the incremental form, as in the paper.
    """

    kp: float = Field(9.0, ge=0.0, description="proportional gain [V/V]")
    ki: float = Field(0.9, ge=0.0, description="integral gain per sample [V/V]")
    kd: float = Field(0.2, ge=0.0, description="derivative gain per sample [V/V]")
    sample_time: Duration = Field(1e-3, description="controller sample time")
    output_limit: Voltage = Field(24.0, description="+/- limit on the controller output")
    derivative_filter: Quantity("s", nonneg=True) = Field(  # type: ignore[valid-type]
        0.0, description="first-order filter time constant on the derivative (0 = none)"
    )


# --------------------------------------------------------------------------- stages
class StageConfig(Strict):
    """Common keys of every stage: the artefacts it reads and the one it writes."""

    reads: list[str] = Field(default_factory=new_list, description="artefact names read")
    writes: str | None = Field(None, description="artefact name written (default: stage name)")

    def array_sizes(self, sample_time: float) -> dict[str, tuple[float, str]]:
        """The largest arrays the stage would allocate from products of its keys.

        Validation refuses any above :data:`MAX_ARRAY_VALUES` (a bare count is checked
        without this method); a stage whose arrays multiply counts overrides it.

        Parameters
        ----------
        sample_time : float
            The manifest's controller sample time [s].

        Returns
        -------
        dict of str to (float, str)
            Dotted key inside the stage -> (values in that array, what the array is).
        """
        return {}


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
        defaults(ControllerConfig), description="the PID of the simulated loop"
    )
    executor: ExecutorSettings = Field(
        defaults(ExecutorSettings),
        description="where batch simulations run (see `hydrocli.executors`); the CLI's "
        "`--executor` / `--scheduler` override it; never part of a stage's parameters",
    )
    artefacts: dict[str, str] = Field(
        default_factory=new_dict, description="artefact name -> path relative to the output folder"
    )
    stages: dict[str, dict[str, Any]] = Field(
        default_factory=new_dict, description="the stages to run and their parameters"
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

        Returns
        -------
        str
        """
        return self.stages[stage].writes or stage

    def artefact_path(self, name: str) -> Path:
        """Path of the artefact called ``name``.

        Parameters
        ----------
        name : str
            Artefact name.

        Returns
        -------
        pathlib.Path
        """
        return self.output_dir / self.model.artefacts[name]

    def producer(self, artefact: str) -> str:
        """The stage that writes the artefact ``artefact``.

        Parameters
        ----------
        artefact : str
            Artefact name.

        Returns
        -------
        str

        Raises
        ------
        KeyError
            If no stage writes it.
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

        Returns
        -------
        Manifest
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

        Returns
        -------
        type[StageConfig]
        """
        ...

    def required_inputs(self, name: str) -> tuple[str, ...]:
        """Stages whose artefacts ``name`` must read.

        Parameters
        ----------
        name : str
            A name in :attr:`NAMES`.

        Returns
        -------
        tuple of str
        """
        ...


_REGISTRY: list[StageRegistry] = []


def use_stages(registry: StageRegistry) -> None:
    """Make ``registry`` the default for :func:`load` and :func:`json_schema`.

    Parameters
    ----------
    registry : StageRegistry
        The known stages; without one, :mod:`hydrocli.stages` once it is imported.
    """
    _REGISTRY[:] = [registry]


def _stages(registry: StageRegistry | None) -> StageRegistry:
    if registry is not None:
        return registry
    if not _REGISTRY:
        raise RuntimeError(
            "hydrocli.manifest: no stage registry (import hydrocli.stages, or pass stages=)"
        )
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

    Returns
    -------
    pathlib.Path
    """
    res = importlib.resources.files("hydrocli") / "experiments" / f"{name}.yaml"
    return Path(str(res))


def resolve_path(arg: str | Path | None) -> tuple[Path, bool]:
    """Map a CLI argument to a manifest file; ``None`` or ``paper``/``quick`` are built-in.

    Parameters
    ----------
    arg : str or pathlib.Path or None
        The CLI's manifest argument.

    Returns
    -------
    path : pathlib.Path
        The manifest file.
    builtin : bool
        Whether it is a packaged manifest.
    """
    if arg is None:
        return builtin_path("paper"), True
    p = Path(arg)
    if not p.exists() and str(arg) in BUILTIN:
        return builtin_path(str(arg)), True
    return p, False


def load(arg: str | Path | None = None, stages: StageRegistry | None = None) -> Manifest:
    """Load and validate a manifest.

    Parameters
    ----------
    arg : str or Path, optional
        Path to a YAML manifest, or ``"paper"`` / ``"quick"`` / ``None`` for a built-in one.
    stages : StageRegistry, optional
        The known stages (default: :mod:`hydrocli.stages`, once imported).

    Returns
    -------
    Manifest

    Raises
    ------
    ManifestError
        On any problem, naming the file, key path and what is expected.
    """
    registry = _stages(stages)
    path, builtin = resolve_path(arg)
    text = _read_bounded(path)
    data, lines = _load_yaml(path, text)
    if not isinstance(data, dict):
        raise ManifestError(path, "", "expected a mapping at the top level (experiment:, ...)")
    try:
        model = ManifestModel.model_validate(data)
    except ValidationError as exc:
        raise _manifest_error(path, exc, lines, ManifestModel) from None
    configs = _validate_stages(path, model, lines, registry)
    base = Path.cwd() if builtin else path.parent
    out = base / model.output if model.output else Path.cwd() / "results" / model.experiment
    return Manifest(path, model, configs, out, builtin, lines)


def _read_bounded(path: Path) -> str:
    """The manifest's text, reading at most :data:`MAX_MANIFEST_BYTES` (``/dev/zero`` ends)."""
    try:
        if path.is_dir():
            raise ManifestError(path, "", "is a folder (expected a YAML manifest)")
        with open(path, "rb") as f:
            data = f.read(MAX_MANIFEST_BYTES + 1)
    except FileNotFoundError:
        raise ManifestError(path, "", "file not found (expected a YAML manifest)") from None
    except OSError as exc:
        raise ManifestError(path, "", f"cannot read the file ({exc.strerror or exc})") from None
    if len(data) > MAX_MANIFEST_BYTES:
        raise ManifestError(
            path, "", f"larger than {MAX_MANIFEST_BYTES >> 10} KiB (not a manifest)"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ManifestError(path, "", f"not UTF-8 text (byte {exc.start})") from None


#: Text libyaml reads as PyYAML does: printable ASCII, tabs and line ends (PyYAML counts
#: more characters as line breaks, and checks others as unprintable, than libyaml does).
_PLAIN_TEXT = re.compile(r"[\t\n\r\x20-\x7e]*")


@functools.lru_cache(maxsize=1)
def _fast_loader() -> type | None:
    """PyYAML's safe loader on libyaml's parser (~8x faster), or None without libyaml.

    Like ``yaml.CSafeLoader`` but with PyYAML's own (Python) composer: the C composer
    recurses on the C stack, so a deeply nested document crashes the interpreter instead of
    raising ``RecursionError``.
    """
    try:
        from yaml._yaml import CParser
    except ImportError:
        return None
    from yaml.composer import Composer
    from yaml.constructor import SafeConstructor
    from yaml.resolver import Resolver

    class _FastSafeLoader(Composer, CParser, SafeConstructor, Resolver):  # type: ignore[misc]
        def __init__(self, stream: str):
            CParser.__init__(self, stream)
            Composer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)

    return _FastSafeLoader


def _load_yaml(path: Path, text: str) -> tuple[Any, dict[tuple[str, ...], int]]:
    """Safe YAML load that also records each key's line and rejects duplicate keys.

    Plain ASCII text is parsed by libyaml (:func:`_fast_loader`); whatever that refuses is
    read again by PyYAML's own parser, so that every error and its message is PyYAML's.
    """
    fast = _fast_loader() if _PLAIN_TEXT.fullmatch(text) else None
    if fast is not None:
        try:
            return _parse(path, text, fast)
        except Exception:  # noqa: BLE001 - PyYAML says what is wrong, in its own words
            pass
    return _parse(path, text, yaml.SafeLoader)


def _parse(path: Path, text: str, loader_class: Any) -> tuple[Any, dict[tuple[str, ...], int]]:
    loader = None
    try:
        loader = loader_class(text)
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines: dict[tuple[str, ...], int] = {}
        _walk(path, node, (), lines, _Budget())
        return loader.construct_document(node), lines
    except RecursionError:
        raise ManifestError(path, "", f"nested deeper than {MAX_YAML_DEPTH} levels") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        if mark:
            where = f"line {mark.line + 1}"
        elif isinstance(exc, yaml.reader.ReaderError):  # an unprintable character
            where = f"line {text.count(chr(10), 0, exc.position) + 1}"
        else:
            where = "?"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ManifestError(path, where, f"YAML syntax error: {problem}") from None
    finally:
        if loader is not None:
            loader.dispose()


@dataclass
class _Budget:
    """Nodes visited so far (aliases count each time they are used) and the open ancestors."""

    nodes: int = 0
    open: set[int] = field(default_factory=set)


def _walk(path: Path, node: yaml.Node, key: tuple[str, ...], lines: dict, budget: _Budget) -> None:
    budget.nodes += 1
    where = ".".join(key)
    if budget.nodes > MAX_YAML_NODES:
        raise ManifestError(
            path, where, f"more than {MAX_YAML_NODES} values after expanding aliases"
        )
    if len(key) > MAX_YAML_DEPTH:
        raise ManifestError(path, where, f"nested deeper than {MAX_YAML_DEPTH} levels")
    if id(node) in budget.open:
        raise ManifestError(path, where, "a YAML alias refers to itself (recursive structure)")
    if isinstance(node, yaml.MappingNode):
        budget.open.add(id(node))
        seen: set[str] = set()
        for k, v in node.value:
            name = str(k.value)[:80]
            if name in seen:
                raise ManifestError(
                    path, ".".join((*key, name)), f"duplicate key (line {k.start_mark.line + 1})"
                )
            seen.add(name)
            lines[(*key, name)] = k.start_mark.line + 1
            _walk(path, v, (*key, name), lines, budget)
        budget.open.discard(id(node))
    elif isinstance(node, yaml.SequenceNode):
        budget.open.add(id(node))
        for i, v in enumerate(node.value):
            lines[(*key, str(i))] = v.start_mark.line + 1
            _walk(path, v, (*key, str(i)), lines, budget)
        budget.open.discard(id(node))


def _manifest_error(
    path: Path,
    exc: ValidationError,
    lines: dict,
    root: type[BaseModel],
    prefix: tuple[str, ...] = (),
) -> ManifestError:
    err = exc.errors()[0]
    loc = tuple(str(p) for p in (*prefix, *err["loc"]))
    key = ".".join(loc)
    line = _nearest_line(lines, loc)
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        msg = "unknown key" + _allowed_keys(root, err)
    elif err["type"] == "missing":
        msg = "required key is missing"
    elif err["type"] in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        ctx = err["ctx"]
        op, bound = next((o, ctx[k]) for k, o in _BOUNDS.items() if k in ctx)
        msg = f"must be {op} {bound:g}, got {err.get('input')!r:.40}"
    elif err["type"] == "string_pattern_mismatch":
        msg = pattern_message(err, _field_description(root, err))
    if line:
        key = f"{key} (line {line})"
    return ManifestError(path, key, msg)


_BOUNDS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


def pattern_message(err: ErrorDetails, description: str | None) -> str:
    """A string that does not have the required form, said in words rather than as a regex.

    Parameters
    ----------
    err : pydantic_core.ErrorDetails
        A ``string_pattern_mismatch`` error.
    description : str or None
        The field's description (what it should look like).

    Returns
    -------
    str
    """
    what = description or "a value of the documented form"
    return f"{err.get('input')!r:.60} is not valid; expected {what}"


def _field_description(root: type[BaseModel], err: ErrorDetails) -> str | None:
    try:
        model = _model_at(root, err["loc"][:-1])
        return model.model_fields[str(err["loc"][-1])].description if model else None
    except Exception:
        return None


def _allowed_keys(root: type[BaseModel], err: ErrorDetails) -> str:
    try:
        model = _model_at(root, err["loc"][:-1])
    except Exception:
        return ""
    return f" (allowed: {', '.join(model.model_fields)})" if model else ""


def _model_at(root: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model of the mapping at ``loc`` inside ``root`` (None if not a plain model)."""
    model: Any = root
    for part in loc:
        if model is None or not hasattr(model, "model_fields"):
            return None
        f = model.model_fields.get(part)
        model = f.annotation if f else None
    return model if model is not None and hasattr(model, "model_fields") else None


def _nearest_line(lines: dict, loc: tuple[str, ...]) -> int | None:
    for n in range(len(loc), 0, -1):
        if loc[:n] in lines:
            return lines[loc[:n]]
    return None


def _validate_stages(
    path: Path, model: ManifestModel, lines: dict, registry: StageRegistry
) -> dict[str, StageConfig]:
    configs: dict[str, StageConfig] = {}
    for name, raw in model.stages.items():
        if name not in registry.NAMES:
            raise ManifestError(
                path,
                _k(lines, "stages", name),
                f"unknown stage (known: {', '.join(registry.NAMES)})",
            )
        params = registry.params_class(name)
        try:
            configs[name] = params.model_validate(raw or {})
        except ValidationError as exc:
            raise _manifest_error(path, exc, lines, params, ("stages", name)) from None
    _check_artefacts(path, model, configs, lines)
    configs = _operating_reads(model, configs, registry)
    _check_record_lengths(path, model, configs, lines)
    _check_array_sizes(path, model, configs, lines)
    order = _topological(path, configs, lines, registry)
    _check_required_inputs(path, configs, order, lines, registry)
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


def _k(lines: dict, *key: str) -> str:
    line = _nearest_line(lines, key)
    return ".".join(key) + (f" (line {line})" if line else "")


def _record_seconds(cfg: StageConfig) -> float:
    """How long the stage's record is: its ``duration``, or the sum of its profile's segments."""
    duration = getattr(cfg, "duration", None)
    if isinstance(duration, float):
        return duration
    segments = getattr(cfg, "profile", None) or []
    return float(sum(getattr(seg, "duration", 0.0) or 0.0 for seg in segments))


def _check_record_lengths(path: Path, model: ManifestModel, configs: dict, lines: dict) -> None:
    """Refuse records longer than :data:`MAX_SAMPLES` at the finest sample time they use."""
    for stage, cfg in configs.items():
        steps = [model.controller.sample_time, getattr(cfg, "sample_time", None)]
        step = min(s for s in steps if isinstance(s, float))
        samples = _record_seconds(cfg) / step
        if samples > MAX_SAMPLES:
            raise ManifestError(
                path,
                _k(lines, "stages", stage, "duration"),
                f"{samples:.3g} samples at a {step:g} s sample time (at most {MAX_SAMPLES:g}); "
                "shorten the record or lengthen the sample time",
            )


def _counts(node: Any, key: tuple[str, ...]) -> dict[tuple[str, ...], int]:
    """Every integer inside a stage's validated parameters, by key path (aliases used)."""
    if isinstance(node, bool):
        return {}
    if isinstance(node, int):
        return {key: node}
    if isinstance(node, BaseModel):
        fields = type(node).model_fields
        items = [(f.alias or n, getattr(node, n)) for n, f in fields.items()]
    elif isinstance(node, dict):
        items = [(str(k), v) for k, v in node.items()]
    elif isinstance(node, list | tuple):
        items = [(str(i), v) for i, v in enumerate(node)]
    else:
        return {}
    out: dict[tuple[str, ...], int] = {}
    for k, v in items:
        out.update(_counts(v, (*key, k)))
    return out


def _check_array_sizes(path: Path, model: ManifestModel, configs: dict, lines: dict) -> None:
    """Refuse a count or product of counts making an array over :data:`ARRAY_BUDGET_BYTES`."""
    budget = f"at most {MAX_ARRAY_VALUES} values, {ARRAY_BUDGET_BYTES >> 20} MiB of float64"
    for stage, cfg in configs.items():
        sizes = {k: (float(v), "a count sizes an array") for k, v in _counts(cfg, ()).items()}
        for dotted, size in cfg.array_sizes(model.controller.sample_time).items():
            sizes[tuple(dotted.split("."))] = size
        for key, (values, what) in sizes.items():
            if values > MAX_ARRAY_VALUES:
                raise ManifestError(
                    path,
                    _k(lines, "stages", stage, *key),
                    f"{values:.3g} values in one array ({what}); {budget}",
                )


#: Files stages write beside an artefact ``x.h5``: the bench recording ``x.recording.h5``.
RESERVED_SUFFIXES = (".recording.h5",)


def _check_artefacts(path: Path, model: ManifestModel, configs: dict, lines: dict) -> None:
    files: dict[str, str] = {}
    for name, rel in model.artefacts.items():
        norm = posixpath.normpath(rel.strip()).casefold()
        if norm in files:
            raise ManifestError(
                path,
                _k(lines, "artefacts", name),
                f"path {rel!r} is the same file as artefact {files[norm]!r}",
            )
        if norm.endswith(RESERVED_SUFFIXES):
            raise ManifestError(
                path,
                _k(lines, "artefacts", name),
                f"path {rel!r} ends in {RESERVED_SUFFIXES[0]!r}, reserved for bench recordings",
            )
        files[norm] = name
        p = PurePosixPath(rel)
        if p.is_absolute() or Path(rel).is_absolute() or ".." in p.parts or not rel.strip():
            raise ManifestError(
                path,
                _k(lines, "artefacts", name),
                f"path {rel!r} must be relative and stay inside the output folder (no '..')",
            )
        if not rel.endswith(".h5"):
            raise ManifestError(path, _k(lines, "artefacts", name), f"path {rel!r} must end in .h5")
    writers: dict[str, str] = {}
    for stage, cfg in configs.items():
        out = cfg.writes or stage
        if out not in model.artefacts:
            raise ManifestError(
                path,
                _k(lines, "stages", stage, "writes"),
                f"artefact {out!r} is not in the artefacts table (add 'artefacts.{out}: {out}.h5')",
            )
        if out in writers:
            raise ManifestError(
                path,
                _k(lines, "stages", stage, "writes"),
                f"artefact {out!r} is already written by stage {writers[out]!r}",
            )
        writers[out] = stage
    for stage, cfg in configs.items():
        for i, a in enumerate(cfg.reads):
            if a not in model.artefacts:
                raise ManifestError(
                    path,
                    _k(lines, "stages", stage, "reads", str(i)),
                    f"artefact {a!r} is not in the artefacts table",
                )
            if a not in writers:
                raise ManifestError(
                    path,
                    _k(lines, "stages", stage, "reads", str(i)),
                    f"artefact {a!r} is not written by any stage in this manifest",
                )
            if writers[a] == stage:
                raise ManifestError(
                    path,
                    _k(lines, "stages", stage, "reads", str(i)),
                    f"stage reads its own output {a!r}",
                )


def _topological(path: Path, configs: dict, lines: dict, registry: StageRegistry) -> list[str]:
    writer = {(c.writes or s): s for s, c in configs.items()}
    deps = {s: {writer[a] for a in c.reads} for s, c in configs.items()}
    rank = {n: i for i, n in enumerate(registry.NAMES)}
    order: list[str] = []
    state: dict[str, int] = {}

    def visit(s: str, trail: tuple[str, ...]) -> None:
        if state.get(s) == 2:
            return
        if state.get(s) == 1:
            cycle = " -> ".join((*trail[trail.index(s) :], s))
            raise ManifestError(
                path, _k(lines, "stages", s, "reads"), f"stages form a cycle: {cycle}"
            )
        state[s] = 1
        for d in sorted(deps[s], key=rank.__getitem__):
            visit(d, (*trail, s))
        state[s] = 2
        order.append(s)

    for s in sorted(configs, key=rank.__getitem__):
        visit(s, ())
    return order


def _check_required_inputs(
    path: Path, configs: dict, order: list[str], lines: dict, registry: StageRegistry
) -> None:
    writer = {(c.writes or s): s for s, c in configs.items()}
    for stage in order:
        have = {writer[a] for a in configs[stage].reads}
        for needed in registry.required_inputs(stage):
            if needed not in have:
                raise ManifestError(
                    path,
                    _k(lines, "stages", stage, "reads"),
                    f"stage {stage!r} needs the artefact written by stage {needed!r}",
                )


def json_schema(stages: StageRegistry | None = None) -> dict[str, Any]:
    """The manifest's JSON Schema, with each known stage's parameters spelled out.

    Parameters
    ----------
    stages : StageRegistry, optional
        The known stages (default: :mod:`hydrocli.stages`, once imported).

    Returns
    -------
    dict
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
