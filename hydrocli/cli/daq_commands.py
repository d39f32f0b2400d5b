"""The bench-link commands: the DAQ emulator and the reference firmware's export."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from hydrocli.cli.common import Json, ManifestArg, Quiet, dump, handle_errors, load


@handle_errors
def daq_emulator(
    manifest_path: ManifestArg = None,
    pty: Annotated[bool, typer.Option("--pty", help="Serve on a new pty; print its path.")] = False,
    tcp: Annotated[
        str | None,
        typer.Option(
            "--tcp", help="Serve on HOST:PORT (e.g. 127.0.0.1:5555); print the socket:// URL."
        ),
    ] = None,
    fault: Annotated[
        list[str] | None,
        typer.Option(
            "--fault",
            help="Inject a fault: KIND@SECONDS[:VALUE] (repeatable); kinds in "
            "docs/daq-protocol.md section 9, e.g. drop, crc, stall, disconnect, loss, nan.",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Sensor-noise seed.")] = 0,
    noise: Annotated[
        float | None,
        typer.Option("--noise", help="Force-sensor noise std [N] (default: bench.sensor.noise)."),
    ] = None,
    listen_all: Annotated[
        bool,
        typer.Option(
            "--listen-all", help="Allow --tcp on every interface (0.0.0.0, ::): anyone can connect."
        ),
    ] = False,
    protocol: Annotated[
        int, typer.Option("--protocol", help="Highest protocol version to speak (1 or 2).")
    ] = 2,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """A DAQ device speaking the hydrocli protocol, backed by the nonlinear plant in real time."""
    # start-up boundary: the emulator simulates the nonlinear plant (numba)
    from hydrocli.daq.emulator_link import run_emulator
    from hydrocli.stages.physics import plant_params

    m = load(manifest_path)
    run_emulator(
        plant_params(m.bench),
        pty=pty,
        tcp=tcp,
        faults=fault or [],
        seed=seed,
        force_noise=m.bench.sensor.noise if noise is None else noise,
        announce=lambda line: _announce(line, quiet=quiet, as_json=as_json),
        listen_all=listen_all,
        max_version=protocol,
    )


@handle_errors
def firmware_export(
    manifest_path: ManifestArg = None,
    to: Annotated[Path, typer.Option("--to", help="Folder to write the sources into.")] = Path(
        "firmware"
    ),
    board: Annotated[
        str, typer.Option("--board", help="host (Linux, plant in the loop) or stm32f4.")
    ] = "host",
    tune: Annotated[
        Path | None, typer.Option("--tune", help="A tune.h5 whose controllers go in the header.")
    ] = None,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """The reference DAQ firmware's C sources with a config header for this manifest."""
    # start-up boundary: the firmware's config header is made from the plant and controllers
    from hydrocli import firmware

    written = firmware.export_manifest(load(manifest_path), to, board=board, tune=tune)
    if as_json:
        dump({"to": str(to), "board": board, "files": [str(p) for p in written]})
    elif not quiet:
        typer.echo(f"{len(written)} files written to {to} (build: make -C {to} {board})")


def _announce(address: str, *, quiet: bool, as_json: bool) -> None:
    """The emulator's address (pty path or socket:// URL), as text or one JSON line."""
    if as_json:
        print(json.dumps({"port": address}), flush=True)
    elif not quiet:
        print(address, flush=True)
