"""Bench targets: the simulator target, the serial DAQ driver, the protocol codec, the emulator.

Layers, like PyMeasure's: transport (a pyserial port from ``serial.serial_for_url``) /
codec (:mod:`~hydrocli.daq.protocol`, pure functions over bytes, with its
:mod:`~hydrocli.daq.framing` and :mod:`~hydrocli.daq.messages`) / driver
(:mod:`~hydrocli.daq.serial_target`, named quantities and one-line errors).  The closed loop,
its interlocks and its incremental recording are in :mod:`~hydrocli.daq.loop`.
"""

__all__ = []
