"""datagen: nonlinear-plant excitation (closed and open loop) and import of recordings."""

from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import PAPER_GAINS
from pydantic import ValidationError

from hydrocli import sources
from hydrocli.errors import InputError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.stages.base import StageContext
from hydrocli.stages.datagen import stage as datagen

DATA = Path(__file__).parent / "data"


def ctx(seed=1, files=None):
    return StageContext(
        "datagen", Bench(), ControllerConfig(**PAPER_GAINS), seed, files=files or {}
    )


def run_import(p, folder):
    """Run an import as the runner does: it reads the file, the stage gets the columns."""
    return datagen.run(p, ctx(files=sources.imported_files(p, folder)))


def params(**kw):
    kw.setdefault("duration", 1.0)
    kw.setdefault("sample_time", 0.01)
    kw.setdefault("configuration", "closed_loop")
    kw.setdefault("excitation", {"kind": "random_steps", "n_steps": 100, "high": "10 kN"})
    return datagen.Params.model_validate(kw)


def test_closed_loop_record():
    out = datagen.run(params(noise_std="20 N"), ctx())
    d = {k: v.data for k, v in out.datasets.items()}
    assert set(d) == {"t", "u", "y", "y_true", "command", "p_s", "x"}
    assert all(v.shape == (100,) for v in d.values())
    np.testing.assert_allclose(np.diff(d["t"]), 0.01)
    assert d["command"].min() >= 0 and d["command"].max() <= 1e4
    assert np.abs(d["u"]).max() <= ControllerConfig(**PAPER_GAINS).output_limit + 1e-9
    r = out.results
    assert r["controller_samples_per_record_sample"] == 10
    assert r["noise_rms"] == pytest.approx(20.0, rel=0.3)
    assert r["source"] == "simulated" and r["excitation"]["high"] == 1e4


def test_closed_loop_follows_slow_steps():
    p = params(excitation={"kind": "random_steps", "n_steps": 5, "low": "2 kN", "high": "8 kN"})
    d = datagen.run(p, ctx()).datasets
    assert np.corrcoef(d["command"].data, d["y_true"].data)[0, 1] > 0.9


def test_reproducible_and_seeded():
    a = datagen.run(params(noise_std="5 N"), ctx(seed=3)).datasets
    b = datagen.run(params(noise_std="5 N"), ctx(seed=3)).datasets
    c = datagen.run(params(noise_std="5 N"), ctx(seed=4)).datasets
    for k in a:
        np.testing.assert_array_equal(a[k].data, b[k].data)
    assert not np.array_equal(a["command"].data, c["command"].data)


def test_integrator_step_independence():
    """The record does not depend on the RK4 step: dt and dt/2 agree to well under 1 N."""
    coarse = datagen.run(params(integrator_step="0.25 ms"), ctx()).datasets
    fine = datagen.run(params(integrator_step="0.125 ms"), ctx()).datasets
    assert coarse["t"].data.size == fine["t"].data.size
    err = np.max(np.abs(coarse["y_true"].data - fine["y_true"].data))
    assert err < 1.0  # N, of a 0-10 kN signal
    assert np.max(np.abs(coarse["u"].data - fine["u"].data)) < 1e-2  # V


def test_adc_quantisation():
    out = datagen.run(params(adc={"bits": 8, "low": "-10 V", "high": "10 V"}), ctx()).datasets
    step = 20.0 / 255 / 1e-3  # N per code
    codes = (out["y"].data + 1e4) / step
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)


def test_sample_time_must_be_a_multiple_of_the_controller():
    with pytest.raises(InputError, match="integer multiple of controller.sample_time"):
        datagen.run(params(sample_time="2.5 ms"), ctx())


@pytest.mark.parametrize("kind", ["prbs", "gbn", "chirp", "multisine"])
def test_open_loop_excitations(kind):
    p = params(
        configuration="open_loop",
        sample_time="1 ms",
        duration=0.5,
        excitation={"kind": kind, "low": "-0.05 V", "high": "0.05 V"},
    )
    out = datagen.run(p, ctx())
    d = out.datasets
    assert "command" not in d
    assert d["u"].data.min() >= -0.05 - 1e-12 and d["u"].data.max() <= 0.05 + 1e-12
    assert np.ptp(d["y_true"].data) > 0


def test_levels_take_the_configuration_unit():
    with pytest.raises(ValidationError, match="excitation.high"):
        params(configuration="open_loop")  # 10 kN is not a voltage
    with pytest.raises(ValidationError, match="kind must be one of random_steps"):
        params(excitation={"kind": "sine"})
    with pytest.raises(ValidationError, match="must exceed"):
        params(excitation={"kind": "random_steps", "low": "5 kN", "high": "1 kN"})


# --------------------------------------------------------------------------- import
def imp(**kw):
    spec = {"file": "recording.csv", "time": "time_s", "input": "valve_V", "force": "force_N"}
    spec.update(kw)
    return datagen.Params.model_validate({"import": spec})


def test_import_csv_relative_to_manifest():
    out = run_import(imp(), DATA)
    d = out.datasets
    assert d["t"].data.size == 400 and d["t"].data[0] == 0.0
    assert out.results["source"] == "imported"
    assert out.results["sample_time"] == pytest.approx(0.01)
    assert len(out.results["sha256"]) == 64
    assert d["y"].data[0] == 0.0 and d["y"].data.max() > 1e3


def test_import_units_and_sensor_volts(tmp_path):
    src = (DATA / "recording.csv").read_text().splitlines()
    rows = (
        [src[0]]
        + [
            f"{float(a) * 1000:g},{float(b) * 1000:g},{float(c) * 1e-3:g}"  # ms, mV, sensor V
            for a, b, c in (r.split(",") for r in src[1:])
        ]
    )
    (tmp_path / "r.csv").write_text("\n".join(rows) + "\n")
    out = run_import(imp(file="r.csv", units={"time": "ms", "input": "mV", "force": "V"}), tmp_path)
    ref = run_import(imp(), DATA)
    for k in ("t", "u", "y"):
        np.testing.assert_allclose(out.datasets[k].data, ref.datasets[k].data, rtol=1e-5)


@pytest.mark.parametrize(
    "dialect",
    [
        {"comments": ["# logger v3", "# channel map: ai0 force, ao0 valve"]},
        {"sep": ";", "decimal": ","},
        {"sep": "\t", "decimal": ","},
        {"sep": "\t", "comments": ["#exported 2026-12-01"]},
    ],
    ids=["comment-lines", "semicolon-decimal-comma", "tab-decimal-comma", "tab"],
)
def test_import_reads_the_csv_dialects_of_data_loggers(tmp_path, dialect):
    sep, decimal = dialect.get("sep", ","), dialect.get("decimal", ".")
    src = (DATA / "recording.csv").read_text().splitlines()
    rows = [src[0].replace(",", sep)] + [
        sep.join(v.replace(".", decimal) for v in r.split(",")) for r in src[1:]
    ]
    (tmp_path / "r.csv").write_text("\n".join(dialect.get("comments", []) + rows) + "\n")
    out = run_import(imp(file="r.csv"), tmp_path)
    ref = run_import(imp(), DATA)
    for k in ("t", "u", "y"):
        np.testing.assert_array_equal(out.datasets[k].data, ref.datasets[k].data)


def test_import_hdf5(tmp_path):
    ref = run_import(imp(), DATA).datasets
    with h5py.File(tmp_path / "r.h5", "w") as f:
        f["run/time_s"] = ref["t"].data
        f["run/valve_V"] = ref["u"].data
        f["run/force_N"] = ref["y"].data
    out = run_import(
        imp(file="r.h5", time="run/time_s", input="run/valve_V", force="run/force_N"), tmp_path
    )
    np.testing.assert_array_equal(out.datasets["y"].data, ref["y"].data)


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"file": "recording_missing_column.csv"}, "column 'force_N' not found"),
        ({"file": "recording_nonmonotonic.csv"}, "not strictly increasing \\(data row 102"),
        ({"file": "recording_nan.csv"}, "'force_N' has 1 missing .* data row 58"),
        ({"file": "recording_jitter.csv"}, "sampling is not uniform"),
        ({"units": {"force": "kN"}}, "over 10x the sensor range; check .*units.force"),
        ({"units": {"time": "h"}}, "implausible .*check .*units.time"),
        ({"file": "nothere.csv"}, "data file not found"),
    ],
)
def test_bad_imports(kw, message):
    with pytest.raises(InputError, match=message) as exc:
        run_import(imp(**kw), DATA)
    assert str(DATA) in str(exc.value) or "nothere" in str(exc.value)


def test_jitter_resampled():
    out = run_import(imp(file="recording_jitter.csv", resample="10 ms"), DATA)
    assert out.results["resampled"] is True
    np.testing.assert_allclose(np.diff(out.datasets["t"].data), 0.01)


def test_import_unit_dimension_checked_at_load():
    with pytest.raises(ValidationError, match="units.force = 'kg'"):
        imp(units={"force": "kg"})
    with pytest.raises(ValidationError, match="excitation cannot be set"):
        datagen.Params.model_validate({"import": {"file": "x.csv"}, "excitation": {}})


def test_bad_import_exit_code_2(cli, write_manifest, tmp_path):
    (tmp_path / "rec.csv").write_text((DATA / "recording_nan.csv").read_text())
    m = {
        "experiment": "imp",
        "output": "out",
        "artefacts": {"datagen": "datagen.h5"},
        "stages": {
            "datagen": {
                "import": {
                    "file": "rec.csv",
                    "time": "time_s",
                    "input": "valve_V",
                    "force": "force_N",
                }
            }
        },
    }
    r = cli("datagen", str(write_manifest(m)))
    assert r.exit_code == 2
    assert "rec.csv: column 'force_N' has 1 missing" in r.output
    assert "Traceback" not in r.output


def test_figure(tmp_path):
    from hydrocli import artefacts

    out = datagen.run(params(), ctx())
    artefacts.write(tmp_path / "d.h5", "datagen", out, {})
    figs = datagen.figures(artefacts.read(tmp_path / "d.h5"))
    assert set(figs) == {"input_output"}


def test_exported_csv_imports_back(cli, tmp_path):
    """`hydrocli export --format csv` of a datagen artefact is a valid import recording."""
    from hydrocli import artefacts

    out = datagen.run(params(noise_std="5 N"), ctx())
    artefacts.write(tmp_path / "datagen.h5", "datagen", out, {})
    r = cli("export", str(tmp_path / "datagen.h5"), "--format", "csv")
    assert r.exit_code == 0, r.output
    csv = next(tmp_path.glob("datagen-csv/data.csv"))
    spec = {
        "file": str(csv),
        "time": "t [s]",
        "input": "u [V]",
        "force": "y [N]",
        "command": "command [N]",
    }
    back = run_import(datagen.Params.model_validate({"import": spec}), Path("."))
    for k in ("t", "u", "y", "command"):
        np.testing.assert_allclose(
            back.datasets[k].data, out.datasets[k].data, rtol=1e-12, atol=1e-9
        )


@pytest.mark.parametrize("period", [10.0, 10e-6])
def test_implausible_sample_period_exit_code_2(cli, write_manifest, tmp_path, period):
    """A period of exactly 10 s (ms read as s) or 10 us (us read as s) is refused, one line."""
    rows = ["time_s,valve_V,force_N"] + [f"{k * period!r},0.1,{100.0 * k}" for k in range(50)]
    (tmp_path / "rec.csv").write_text("\n".join(rows) + "\n")
    m = {
        "experiment": "imp",
        "output": "out",
        "artefacts": {"datagen": "datagen.h5"},
        "stages": {
            "datagen": {
                "import": {
                    "file": "rec.csv",
                    "time": "time_s",
                    "input": "valve_V",
                    "force": "force_N",
                }
            }
        },
    }
    r = cli("datagen", str(write_manifest(m)))
    assert r.exit_code == 2, r.output
    assert f"median sample period {period:g} s is implausible" in r.output
    errors = [line for line in r.output.splitlines() if "error" in line]
    assert "Traceback" not in r.output and len(errors) == 1


def test_resample_brings_a_fast_record_into_range(tmp_path):
    rows = ["time_s,valve_V,force_N"] + [f"{k * 2e-5!r},0.1,{float(k)}" for k in range(5000)]
    (tmp_path / "rec.csv").write_text("\n".join(rows) + "\n")
    out = run_import(imp(file="rec.csv", resample="1 ms"), tmp_path)
    assert out.results["sample_time"] == pytest.approx(1e-3)
    with pytest.raises(ValidationError, match="resample .* must lie between"):
        imp(resample="1 s")


def test_a_resample_beyond_the_record_budget_is_refused_before_allocating(cli, write_manifest):
    """2000 s at 0.1 ms would be 2e7 samples: one line, exit 2, at import."""
    folder = write_manifest(text="x: 1").parent
    rows = ["time_s,valve_V,force_N"] + [f"{k / 20!r},0.1,{float(k % 7)}" for k in range(40001)]
    (folder / "rec.csv").write_text("\n".join(rows) + "\n")
    spec = {"file": "rec.csv", "time": "time_s", "input": "valve_V", "force": "force_N"}
    m = {
        "experiment": "imp",
        "artefacts": {"datagen": "datagen.h5"},
        "stages": {"datagen": {"import": {**spec, "resample": "0.1 ms"}}},
    }
    r = cli("datagen", str(write_manifest(m)))
    assert r.exit_code == 2, r.output
    errors = [x for x in r.output.splitlines() if "error" in x]
    assert len(errors) == 1 and "Traceback" not in r.output, r.output
    line = errors[0]
    assert "rec.csv: stages.datagen.import.resample" in line and "2e+07 samples" in line, line
    assert "at most 1e+07" in line


def test_a_duplicated_csv_column_is_one_line_exit_2(cli, write_manifest):
    """pandas would silently rename the second 'force_N' to 'force_N.1'."""
    folder = write_manifest(text="x: 1").parent
    rows = ["time_s,valve_V,force_N,force_N"] + [f"{k / 100!r},0.1,{k},{-k}" for k in range(50)]
    (folder / "rec.csv").write_text("\n".join(rows) + "\n")
    spec = {"file": "rec.csv", "time": "time_s", "input": "valve_V", "force": "force_N"}
    m = {"experiment": "imp", "artefacts": {"datagen": "datagen.h5"}}
    m["stages"] = {"datagen": {"import": spec}}
    r = cli("datagen", str(write_manifest(m)))
    assert r.exit_code == 2, r.output
    errors = [x for x in r.output.splitlines() if "error" in x]
    assert len(errors) == 1 and "Traceback" not in r.output, r.output
    assert "rec.csv: column 'force_N' appears twice in the header (columns 3 and 4)" in errors[0]


def test_the_stage_reads_no_file_itself(tmp_path):
    """The runner reads the recording (sources.imported_files); the stage only gets arrays."""
    (tmp_path / "recording.csv").write_text((DATA / "recording.csv").read_text())
    with pytest.raises(InputError, match="'recording.csv' was not handed to the stage"):
        datagen.run(imp(), ctx())  # no files in the context: no silent read from disk
    files = sources.imported_files(imp(), tmp_path)
    assert files["recording.csv"].path == tmp_path / "recording.csv"
    (tmp_path / "recording.csv").unlink()  # gone from disk: the stage still has the columns
    out = datagen.run(imp(), ctx(files=files))
    assert out.results["sha256"] == files["recording.csv"].sha256
