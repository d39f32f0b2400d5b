"""Bench validation: the tuned controllers in closed loop on the simulator or a real DAQ.

Each controller from the tune artefact runs on the command profile (default: a 5000 N step,
then a few other levels) at the controllers' sample rate, against the target the
manifest names (``target: simulator`` or ``serial``; the CLI's ``--target/--port/--baud``
override it).  See :mod:`hydrocli.daq.loop` for the interlocks and what happens on a fault.

The runner hands over the target unopened (``ctx.target``: the stage opens, drives and closes
it) and a recorder (``ctx.recorder``: the run is written *while* it runs, on
``<artefact>.recording.h5``, ending ``complete`` or ``aborted`` with every sample up to the
fault).  The simulator does no I/O and, as fast as possible, records no wall-clock timing, so
its artefact is byte-reproducible; serial and real-time runs record host loop timing.
"""

__all__: list[str] = []
