"""The reference DAQ firmware (portable C99) and its export for a manifest.

The C sources ship inside this package: ``src/`` is the device (framing, CRCs, the v1/v2
command state machine, host-run and device-run loops with the PID and the frozen BP-PID of
:mod:`hydrocli.control.kernels`, the setpoint table, the send FIFO, faults and the safe
state), ``hal/host`` a Linux build with the nonlinear plant in the loop (a device on a pty or
TCP for ``hydrocli bench``), ``hal/stm32f4`` an STM32F405/407 board port.  The only
board-specific interface is ``src/hal.h``.

:func:`export` writes the sources and a generated ``hydrocli_config.h`` (:func:`config_header`:
identity, rates, FIFO and table sizes, sensor scaling, valve range, the bench's plant model
for plant-in-the-loop builds and the tuned controllers as CONTROLLER payloads).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

from hydrocli import artefacts
from hydrocli.control.bppid import BPPID
from hydrocli.control.store import load_controllers
from hydrocli.daq import protocol as P
from hydrocli.daq.serial_target import controller_message
from hydrocli.errors import InputError
from hydrocli.manifest import Bench, Manifest
from hydrocli.plant import nonlinear as nl
from hydrocli.stages.physics import plant_params

__all__ = [
    "BOARDS",
    "DSAMPLE_RECORD",
    "FirmwareConfig",
    "config_header",
    "export",
    "export_manifest",
    "manifest_rate",
    "sources",
]

VERSION = "1.0"
#: Bytes one DSAMPLE with the four channels takes in the FIFO (type, length, payload).
DSAMPLE_RECORD = 2 + 48
#: Board -> (FIFO samples, table entries, highest rate): what fits its RAM.
BOARDS: dict[str, tuple[int, int, float]] = {
    "host": (4096, 1 << 16, 5000.0),
    "stm32f4": (2048, 4096, 2000.0),  # 128 KB SRAM at 0x20000000
}
#: The least a FIFO must hold (docs/daq-protocol.md section 5) [s].
MIN_BUFFER = 2.0
_SKIP = ("__init__.py", "__pycache__", "build")


class FirmwareConfig:
    """What the generated configuration header fixes at compile time.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section (sensor gain and range, amplifier supply, plant).
    board : str
        One of :data:`BOARDS`.
    rate : float
        The rate the bench runs at [Hz] (the FIFO must hold :data:`MIN_BUFFER` at it).
    controllers : dict
        Name -> tuned controller (PID or BPPID) to embed as CONTROLLER payloads.
    pressure_full_scale : float
        Pressure at 10 V on the transducer inputs [Pa].
    """

    def __init__(
        self,
        bench: Bench,
        board: str = "host",
        rate: float = 1000.0,
        controllers: dict[str, Any] | None = None,
        pressure_full_scale: float = 25e6,
    ):
        if board not in BOARDS:
            raise InputError(f"board {board!r}: expected one of {', '.join(BOARDS)}")
        self.bench, self.board, self.rate = bench, board, float(rate)
        self.controllers = dict(controllers or {})
        self.pressure_full_scale = float(pressure_full_scale)
        self.fifo_samples, self.table, self.max_rate = BOARDS[board]
        if self.fifo_samples / self.rate < MIN_BUFFER:
            raise InputError(
                f"board {board}: its FIFO of {self.fifo_samples} samples holds "
                f"{self.fifo_samples / self.rate:.2f} s at {self.rate:g} Hz; the protocol needs "
                f"{MIN_BUFFER:g} s (run at <= {self.fifo_samples / MIN_BUFFER:g} Hz)"
            )


def sources() -> dict[str, bytes]:
    """The firmware's shipped files (C sources, headers, Makefile, linker script).

    Returns
    -------
    dict of str to bytes
        Path relative to the firmware folder -> content.
    """
    out: dict[str, bytes] = {}
    _collect(resources.files(__name__), "", out)
    return out


def _collect(node: Any, prefix: str, out: dict[str, bytes]) -> None:
    for child in node.iterdir():
        if child.name in _SKIP or child.name.endswith(".pyc"):
            continue
        rel = f"{prefix}{child.name}"
        if child.is_dir():
            _collect(child, rel + "/", out)
        else:
            out[rel] = child.read_bytes()


def _c(x: float) -> str:
    """A C double literal that reads back as exactly ``x``."""
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    text = repr(float(x))
    return text if any(c in text for c in ".e") else text + ".0"


def _array(values: Any) -> str:
    return "{" + ", ".join(_c(float(v)) for v in values) + "}"


def _payloads(controllers: dict[str, Any], sensor_gain: float) -> list[tuple[str, bytes]]:
    """The CONTROLLER payload of each controller the device can run (frozen ones)."""
    out = []
    for name, c in controllers.items():
        if isinstance(c, BPPID) and c.learning:
            continue  # online learning runs host-run only
        out.append((name, P.encode_payload(controller_message(c, sensor_gain))))
    return out


def config_header(cfg: FirmwareConfig) -> str:
    """The ``hydrocli_config.h`` for ``cfg``.

    Parameters
    ----------
    cfg : FirmwareConfig

    Returns
    -------
    str
        C99 header text.
    """
    b = cfg.bench
    params = plant_params(b)
    par = nl.pack(params)[0]
    s0 = nl.initial_state(params)[0]
    k_ff = b.sensor.gain
    tuned = _payloads(cfg.controllers, k_ff)
    lines = [
        "/* Generated by `hydrocli firmware export`: the board's compile-time settings. */",
        "#ifndef HYDROCLI_CONFIG_H",
        "#define HYDROCLI_CONFIG_H",
        "",
        f'#define HYDROCLI_IDENTITY "hydrocli reference-fw {cfg.board} sn 0 fw {VERSION}"',
        f"#define HYDROCLI_MAX_RATE {_c(cfg.max_rate)}",
        f"#define HYDROCLI_NOMINAL_RATE {_c(cfg.rate)}",
        "#define HYDROCLI_CHANNELS 0x0F /* force, p1, p2, p_s */",
        f"#define HYDROCLI_FIFO_BYTES ({cfg.fifo_samples} * {DSAMPLE_RECORD})",
        f"#define HYDROCLI_TABLE_SIZE {cfg.table}",
        f"#define HYDROCLI_VALVE_MAX {_c(b.amplifier.supply_voltage)} /* amplifier input [V] */",
        f"#define HYDROCLI_FORCE_RANGE {_c(b.sensor.range)} /* [N] */",
        "/* channel = gain * ADC-input volts + offset: force [N], p1, p2, p_s [Pa] */",
        f"#define HYDROCLI_SENSOR_GAIN {_array([1.0 / k_ff] + [cfg.pressure_full_scale / 10] * 3)}",
        "#define HYDROCLI_SENSOR_OFFSET {0.0, 0.0, 0.0, 0.0}",
        "/* FAULT 5 after this many consecutive overruns */",
        "#define HYDROCLI_OVERRUN_FAULT_TICKS 10",
        "",
        "/* The bench's plant (hydrocli/plant/nonlinear.py pack, initial_state) for builds with",
        " * the plant in the loop. */",
        f"#define HYDROCLI_PLANT_PARAMS {_array(par)}",
        f"#define HYDROCLI_PLANT_STATE0 {_array(s0)}",
        f"#define HYDROCLI_PLANT_DT_MAX {_c(nl.DT_MAX)}",
        "",
        "/* The tuned controllers the device can run, as CONTROLLER payloads. */",
        f"#define HYDROCLI_TUNED_COUNT {len(tuned)}",
    ]
    names = ", ".join(f'"{n}"' for n, _ in tuned) or '""'
    lines.append(f"#define HYDROCLI_TUNED_NAMES {{{names}}}")
    sizes = ", ".join(str(len(p)) for _, p in tuned) or "0"
    lines.append(f"#define HYDROCLI_TUNED_SIZES {{{sizes}}}")
    data = ", ".join("{" + ", ".join(f"0x{x:02x}" for x in p) + "}" for _, p in tuned)
    lines.append(f"#define HYDROCLI_TUNED_PAYLOADS {{{data or '{0}'}}}")
    lines.append(f"#define HYDROCLI_TUNED_MAX {max([len(p) for _, p in tuned] or [1])}")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def export(
    bench: Bench,
    to: Path,
    board: str = "host",
    rate: float = 1000.0,
    tune: Path | None = None,
) -> list[Path]:
    """Write the firmware sources and their generated configuration header into ``to``.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section.
    to : pathlib.Path
        Destination folder (created; files in it are replaced).
    board : str, optional
        One of :data:`BOARDS`; the header sizes the FIFO and table for it.
    rate : float, optional
        The bench's loop rate [Hz].
    tune : pathlib.Path, optional
        A tune artefact: its controllers go into the header.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    controllers = load_controllers(artefacts.read(tune, "tune")) if tune is not None else {}
    cfg = FirmwareConfig(bench, board, rate, controllers)
    written = []
    for rel, data in sources().items():
        if rel == "hydrocli_config.h":
            continue  # the generated one below
        artefacts.write_bytes(to / rel, data)
        written.append(to / rel)
    artefacts.write_text(to / "hydrocli_config.h", config_header(cfg))
    written.append(to / "hydrocli_config.h")
    return written


def manifest_rate(m: Manifest) -> float:
    """The loop rate a manifest's bench runs at: ``stages.bench.rate``, else the controller's.

    Parameters
    ----------
    m : Manifest

    Returns
    -------
    float
        [Hz]
    """
    rate = getattr(m.stages.get("bench"), "rate", None)
    return float(rate) if rate else 1.0 / m.controller.sample_time


def export_manifest(
    m: Manifest, to: Path, board: str = "host", tune: Path | None = None
) -> list[Path]:
    """:func:`export` for a loaded manifest: its bench section at its bench's rate.

    Parameters
    ----------
    m : Manifest
    to : pathlib.Path
        Destination folder.
    board : str, optional
        One of :data:`BOARDS`.
    tune : pathlib.Path, optional
        A tune artefact whose controllers go into the header.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    return export(m.bench, to, board=board, rate=manifest_rate(m), tune=tune)
