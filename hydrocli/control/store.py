"""Tuned controllers in and out of a tune artefact.

Layout (per controller ``<name>``, e.g. ``pid``, ``optimised``, ``bppid``)::

    controllers/<name>/settings   JSON text: PID.as_dict() or BPPID.state_dict()
                                  (the complete controller: type, gains, sample time, limits,
                                  and for BP-PID the network weights and momentum)
    controllers/<name>/gains      (3,) the (kp, ki, kd) per-sample gains it starts with
    controllers/<name>/W1 b1 W2 b2   BP-PID weights as arrays (readable from h5dump/MATLAB)

:func:`load_controllers` rebuilds ``{name: PID | BPPID}`` from an artefact (anything with
``.data`` / ``[]``, e.g. :class:`hydrocli.artefacts.Artefact`); the bench stage calls it.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.errors import ArtefactError
from hydrocli.outputs import Dataset

__all__ = ["settings_of", "from_settings", "to_datasets", "load_controllers"]

PREFIX = "controllers"


def settings_of(controller: PID | BPPID) -> dict[str, Any]:
    """The controller's complete JSON-able settings.

    Parameters
    ----------
    controller : hydrocli.control.pid.PID or hydrocli.control.bppid.BPPID
        The controller.

    Returns
    -------
    dict
        ``PID.as_dict()`` or ``BPPID.state_dict()`` (with ``type``).
    """
    if isinstance(controller, BPPID):
        return controller.state_dict()
    return controller.as_dict()


def from_settings(settings: dict[str, Any]) -> PID | BPPID:
    """Inverse of :func:`settings_of`.

    Parameters
    ----------
    settings : dict
        What :func:`settings_of` returned.

    Returns
    -------
    hydrocli.control.pid.PID or hydrocli.control.bppid.BPPID

    Raises
    ------
    ValueError
        For an unknown controller ``type``.
    """
    s = dict(settings)
    kind = s.pop("type", None)
    if kind == "pid":
        return PID(**s)
    if kind == "bppid":
        return BPPID.from_state(settings)
    raise ValueError(f"unknown controller type {kind!r}")


def to_datasets(name: str, controller: PID | BPPID) -> dict[str, Dataset]:
    """Datasets that store ``controller`` under ``controllers/<name>/``.

    Parameters
    ----------
    name : str
        The controller's name (``pid``, ``optimised``, ``bppid``).
    controller : hydrocli.control.pid.PID or hydrocli.control.bppid.BPPID
        The controller.

    Returns
    -------
    dict of str to hydrocli.outputs.Dataset
    """
    base = f"{PREFIX}/{name}"
    text = json.dumps(settings_of(controller), sort_keys=True, separators=(",", ":"))
    out = {
        f"{base}/settings": Dataset(text, "", f"{name}: complete controller settings (JSON)"),
        f"{base}/gains": Dataset(
            np.array(controller.gains, dtype=float),
            "",
            f"{name}: initial per-sample (kp, ki, kd) of Eq. 19",
        ),
    }
    if isinstance(controller, BPPID):
        for k, v in controller.weights.items():
            out[f"{base}/{k}"] = Dataset(v.copy(), "", f"{name}: network weights {k}")
    return out


def load_controllers(artefact: Any) -> dict[str, PID | BPPID]:
    """Rebuild the tuned controllers stored in a tune artefact, in the stored order.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        A tune artefact.

    Returns
    -------
    dict
        ``{name: PID | BPPID}``; BP-PIDs come back with their stored weights, learning on/off
        as tuned, and a fresh signal history.
    """
    names = _names(artefact)
    if not names:
        raise ArtefactError(
            f"{getattr(artefact, 'path', 'artefact')}: holds no controllers "
            f"(expected {PREFIX}/<name>/settings)"
        )
    out: dict[str, PID | BPPID] = {}
    for name in names:
        raw = artefact[f"{PREFIX}/{name}/settings"]
        text = raw.item() if isinstance(raw, np.ndarray) else raw
        text = text.decode("ascii") if isinstance(text, bytes) else str(text)
        try:
            out[name] = from_settings(json.loads(text))
        except (ValueError, TypeError, KeyError) as exc:
            raise ArtefactError(
                f"controller {name!r} in the tune artefact is unreadable ({exc})"
            ) from None
    return out


def _names(artefact: Any) -> list[str]:
    data = getattr(artefact, "data", artefact)
    found = sorted(
        k.split("/")[1] for k in data if k.startswith(PREFIX + "/") and k.endswith("/settings")
    )
    order = list(getattr(artefact, "results", {}).get("controller_order", []))
    return [n for n in order if n in found] + [n for n in found if n not in order]
