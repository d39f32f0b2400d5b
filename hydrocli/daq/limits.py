"""What the DAQ protocol can carry, without the codec: a manifest's bench section is checked
against these when it is validated (``hydrocli validate`` loads no frame or message class).

:mod:`hydrocli.daq.protocol` imports and re-exports them.
"""

from __future__ import annotations

import math

__all__ = ["WATCHDOG_RANGE_MS", "watchdog_ms"]

#: The device watchdog on the wire: whole milliseconds, u16, at least 1 ms.
WATCHDOG_RANGE_MS = (1, 0xFFFF)


def watchdog_ms(seconds: float) -> int:
    """The watchdog as the wire carries it: whole milliseconds within :data:`WATCHDOG_RANGE_MS`.

    Parameters
    ----------
    seconds : float
        The watchdog [s].

    Returns
    -------
    int
        Milliseconds.

    Raises
    ------
    ValueError
        If ``seconds`` is not a whole number of milliseconds in range (no silent rounding).
    """
    ms = seconds * 1e3
    lo, hi = WATCHDOG_RANGE_MS
    if not (math.isfinite(ms) and lo <= round(ms) <= hi and abs(ms - round(ms)) < 1e-6):
        raise ValueError(
            f"watchdog {seconds * 1e3:g} ms: the DAQ protocol carries whole milliseconds "
            f"{lo} .. {hi} ms"
        )
    return round(ms)
