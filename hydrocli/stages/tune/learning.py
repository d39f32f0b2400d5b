"""Does the BP-PID's online learning help, scenario by scenario?  A check per scenario.

``results["bppid_learning"]`` holds each scenario's whole-run IAE with learning and with the
same initial network frozen; ``bppid_learning_<scenario>`` fails when learning makes the IAE
worse by more than ``bppid.max_learning_loss`` percent -- online adaptation of Eq. 16-18 is
no promise of improvement (docs/controllers.md gives the measured range).
"""

from __future__ import annotations

from typing import Any

from hydrocli.outputs import check

__all__ = ["learning_checks"]


def learning_checks(learning: dict[str, dict[str, float]], max_loss: float) -> list[dict[str, Any]]:
    """One check per scenario: learning's IAE change [%] against the frozen network (negative:
    worse), limit ``-max_loss``."""
    out = []
    for name, v in learning.items():
        gain = float(v["improvement_percent"])
        verdict = (
            f"lowers the IAE by {gain:.3g} %" if gain >= 0 else f"makes the IAE {-gain:.3g} % worse"
        )
        out.append(
            check(
                f"bppid_learning_{name}",
                gain,
                -max_loss,
                "%",
                ">=",
                f"scenario {name}: online learning {verdict} than the same network frozen "
                f"({v['iae_learning']:.4g} vs {v['iae_frozen']:.4g} V s; allowed: "
                f"{max_loss:g} % worse)",
            )
        )
    return out
