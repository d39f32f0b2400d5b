"""Regenerate the small import fixtures ``recording*.csv`` (run from the repository root).

A 4 s record of a linear plant (its parameters in ``recording.json``: the default bench's
nominal model when generated, with omega_r = 2 rad/s) driven by random valve-command steps,
sampled at 10 ms; each ``recording_*.csv`` has one defect.
"""

import json
from pathlib import Path

import numpy as np

from hydrocli import signals
from hydrocli.ident.model import simulate
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.physics import from_bench

HERE = Path(__file__).parent


def main() -> None:
    model = from_physical(from_bench(Bench())).with_(omega_r=2.0)
    (HERE / "recording.json").write_text(json.dumps(model.as_dict(), indent=1) + "\n")
    dt = 0.01
    t = np.arange(400) * dt
    u = 0.05 + signals.random_steps(t, 40, 4.0, -0.1, 0.1, np.random.default_rng(5))
    force = simulate(*model.num_den(), u, dt) / 1e-3  # sensor V -> N
    rows = [f"{a:.2f},{b:.6f},{c:.3f}" for a, b, c in zip(t, u, force, strict=True)]
    header = "time_s,valve_V,force_N"
    write("recording.csv", header, rows)
    write(
        "recording_missing_column.csv", "time_s,valve_V", [",".join(r.split(",")[:2]) for r in rows]
    )
    bad = rows.copy()
    bad[100], bad[101] = bad[101], bad[100]
    write("recording_nonmonotonic.csv", header, bad)
    bad = rows.copy()
    bad[57] = bad[57].rsplit(",", 1)[0] + ","
    write("recording_nan.csv", header, bad)
    jitter = t + np.where(np.arange(t.size) % 7 == 3, 0.004, 0.0)
    write(
        "recording_jitter.csv",
        header,
        [f"{a:.3f}," + r.split(",", 1)[1] for a, r in zip(jitter, rows, strict=True)],
    )


def write(name: str, header: str, rows: list[str]) -> None:
    (HERE / name).write_text(header + "\n" + "\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
