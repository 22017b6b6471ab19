"""The command line ``python -m bayescrash.calibrate``."""

from __future__ import annotations

import json

import pytest

from bayescrash.cli.calibrate import build_parser, main
from bayescrash.recordings import write_recording_csv
from bayescrash.signal.iso18571 import grade


@pytest.fixture(scope="module")
def csv_path(tmp_path_factory, make_pulse):
    rec = make_pulse(3, masses=("m1", "m2"))
    path, _ = write_recording_csv(rec, tmp_path_factory.mktemp("rec") / "pulse.csv")
    return path


def test_parser_reads_the_documented_options():
    args = build_parser().parse_args(["rec.csv", "--channel", "95:m1", "--prior", "weak_damping"])
    assert args.recording == "rec.csv" and args.channel == ["95:m1"]
    assert args.prior == "weak_damping" and args.noise == "gp"


def test_help_teaches(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "--channel 95:m1 --channel 93:m2" in out and "--prior" in out and "weak_damping" in out
    # the convergence rule is one object: the help, the sampler and the assessment read it
    from bayescrash.inference.convergence import RULE
    from bayescrash.inference.sampler import SamplerSettings

    assert RULE.describe() in out
    assert SamplerSettings().min_tau_multiple == RULE.tau_multiple == 50.0
    assert (RULE.rhat_max, RULE.ess_min) == (1.01, 400.0)


def test_cli_on_synthetic_csv(csv_path, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(
        [
            str(csv_path),
            "--channel",
            "m1",
            "--channel",
            "m2:m2",
            "--quick",
            "--max-steps",
            "400",
            "--jobs",
            "2",
            "--out",
            str(out),
            "--seed",
            "3",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("parameters", "converged", "rhat_max", "ess_bulk_min", "wall_s"):
        assert key in summary
    assert set(summary["parameters"]) == {"k1", "k2", "c1", "c2"}
    for stats in summary["parameters"].values():
        assert set(stats) == {"mean", "sd", "q05", "q95"}
        assert stats["q05"] <= stats["mean"] <= stats["q95"]
    assert isinstance(summary["converged"], bool)
    assert summary["processes"] in (1, 2)  # --jobs 2 is the most; the run's probe decides
    assert set(summary["rating"]) == {"acc_m1", "acc_m2"}
    for rating in summary["rating"].values():
        for key in ("corridor", "phase", "magnitude", "slope", "overall"):
            assert 0.0 <= rating[key] <= 1.0
        assert rating["grade"] == grade(rating["overall"])
    assert (out / "posterior.nc").is_file()
    assert (out / "report.html").is_file() and (out / "report.md").is_file()
    assert "ISO/TS 18571" in (out / "report.md").read_text()
    for fig in ("pair", "trace", "predictive_acc_m1", "residuals_acc_m2"):
        assert (out / f"{fig}.png").is_file()
    text = capsys.readouterr().out
    assert str(out) in text and "paper" in text


@pytest.mark.parametrize(
    "args, message",
    [
        (["/no/such/recording.csv"], "no such file"),
        (["{csv}", "--prior", "wobbly"], "known designs"),
        (["{csv}", "--channel", "99"], "no channel"),
        (["{csv}", "--channel", "m1:m7"], "m1, m2"),
        (["{csv}", "--cfc", "abc"], "CFC"),
        (["{csv}", "--m1-kg", "0"], "strictly between 0 and the test mass"),
        (["{csv}", "--m1-kg", "1e6"], "strictly between 0 and the test mass"),
        (["{csv}", "--jobs", "0"], "--jobs must be at least 1"),
        (["{csv}", "--bogus"], ""),
    ],
)
def test_bad_input_exits_2(args, message, csv_path, tmp_path, capsys):
    argv = [a.replace("{csv}", str(csv_path)) for a in args] + ["--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message.lower() in err.lower()


def test_missing_default_recording_exits_2(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("BAYESCRASH_DATA", str(tmp_path))
    assert main(["--out", str(tmp_path / "o")]) == 2
    assert "give a RECORDING" in capsys.readouterr().err


def test_cli_on_real_v10146(v10146_path, tmp_path, capsys):
    out = tmp_path / "v10146"
    code = main(
        [
            str(v10146_path),
            "--channel",
            "95:m1",
            "--channel",
            "93",
            "--quick",
            "--out",
            str(out),
            "--no-figures",
        ]
    )
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    assert [(c["id"], c["mass"]) for c in s["channels"]] == [("095", "m1"), ("093", "m2")]
    assert all(c["window_s"] == [0.0, 0.15] for c in s["channels"])
    # the header's 57.09 km/h and test weight, the default 25% front mass
    assert s["model"]["v0_mps"] == pytest.approx(57.09 / 3.6, rel=1e-9)
    assert s["model"]["m1_kg"] == pytest.approx(0.25 * (s["model"]["m1_kg"] + s["model"]["m2_kg"]))
    assert s["design"] == "default" and s["likelihood"]["noise"] == "gp"
    names = {f"{b}_{c}" for b in ("disc_sd", "disc_time") for c in ("095", "093")}
    assert set(s["noise_parameters"]) == names
    # sensor noise measured on the 50 ms before contact: 0.1-1 m/s^2 after CFC60
    for c in s["channels"]:
        assert 0.1 < c["sensor_sd_precontact_mps2"] < 1.0
        assert c["n_velocity_points"] == 15
    assert any("static crush 456 mm" in e for e in s["likelihood"]["evidence"])
    for name, stats in {**s["parameters"], **s["noise_parameters"]}.items():
        assert 0 < stats["q05"] <= stats["mean"] <= stats["q95"], name
    # a real mid-size car: front stiffness 0.1-10 MN/m, in line with the least squares
    k1 = s["parameters"]["k1"]
    assert 1e5 < k1["mean"] < 1e7
    assert k1["q05"] / 3 < s["lsq"]["values"]["k1"] < 3 * k1["q95"]
    for fit in s["fit"].values():
        assert fit["rmse_mps2"] < fit["data_rms_mps2"]
        assert fit["rmse_mps2"] < fit["raw_rms_mps2"]
    import arviz as az

    idata = az.from_netcdf(out / "posterior.nc")
    assert {"posterior", "log_likelihood", "sample_stats", "observed_data"} <= set(idata.groups())
    assert set(idata.log_likelihood.data_vars) == {
        "acc_095",
        "acc_093",
        "vel_095",
        "vel_093",
        "static_crush",
    }


def test_m1_option_sets_the_masses(csv_path):
    from bayescrash.cli.options import with_masses
    from bayescrash.model.vehicle import Vehicle
    from bayescrash.recordings import load_recording

    assert with_masses(csv_path, None) == csv_path
    total = load_recording(csv_path).metadata.test_mass_kg
    vehicle = Vehicle.from_metadata(with_masses(csv_path, 0.125 * total).metadata)
    assert vehicle.m1_kg == pytest.approx(0.125 * total)
    assert vehicle.m1_kg + vehicle.m2_kg == pytest.approx(total)
