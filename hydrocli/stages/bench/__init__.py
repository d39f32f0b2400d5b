"""Bench validation: the tuned controllers in closed loop on the simulator or a real DAQ.

Each controller from the tune artefact runs on the command profile (default: a 5000 N step,
then a few other levels) at the controllers' sample rate, against the target the
manifest names (``target: simulator`` or ``serial``; the CLI's ``--target/--port/--baud``
override it).  See :mod:`hydrocli.daq.loop` for the interlocks and what happens on a fault.

Target and recording: ``run()`` opens no port and no file itself.  The runner builds the
target (:func:`hydrocli.sources.bench_target`, for a stage declared ``drives_target``) and hands
it over unopened in ``ctx.target``; the stage opens, drives and closes it.  A bench run must be
written *while* it runs, so the runner passes a recorder factory in ``ctx.recorder`` (a callable
``recorder(attrs) -> Sink``, an :class:`hydrocli.artefacts.Recording` on
``<artefact>.recording.h5``) for a stage declared ``records``.  Without one (tests,
library use) the rows are kept in memory only.  The recording ends ``complete`` -- the same
rows are then in the artefact -- or ``aborted`` with the reason, holding every sample up to the
fault.

Ports: with ``target: serial`` the stage talks to the DAQ through :mod:`hydrocli.daq` (the one
package that touches ports); the simulator target does no I/O, and as fast as possible it
records no wall-clock timing, so its artefact is byte-reproducible.  Serial and real-time runs
record host loop timing (period, latency), which no run repeats exactly.
"""

__all__: list[str] = []
