"""Controllers (discrete PID, BP-neural-network PID), closed-loop simulation, step metrics.

Modules: :mod:`~hydrocli.control.pid` (Eq. 19 PID, ZOH loop simulation),
:mod:`~hydrocli.control.bppid` (Eq. 16-24 network), :mod:`~hydrocli.control.metrics`
(step metrics), :mod:`~hydrocli.control.design` (optimised PID, margins),
:mod:`~hydrocli.control.store` (controllers in/out of the tune artefact:
``load_controllers(artefact) -> {name: PID | BPPID}``).
"""

from typing import Any

__all__ = []


def __getattr__(name: str) -> Any:
    # lazy, so importing hydrocli.control.pid does not pull in the artefact layer
    if name == "load_controllers":
        from hydrocli.control.store import load_controllers

        return load_controllers
    raise AttributeError(name)
