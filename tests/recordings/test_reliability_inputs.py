"""Hostile input: encodings, truncation, conflicting keys, bounded messages (issue 14)."""

from __future__ import annotations

import io
import json
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bayescrash.cli.calibrate import main as calibrate
from bayescrash.cli.diagnose import main as diagnose
from bayescrash.errors import (
    DataQualityWarning,
    EncodingError,
    InvalidMetadataError,
    PlausibilityWarning,
    RecordingError,
    TruncatedFileError,
)
from bayescrash.recordings import load_recording, read_recording_csv
from bayescrash.recordings.validation import quote

SIDE = {"test_mass_kg": 1500, "impact_speed_mps": 15.0}


def _csv_text(n: int = 60, header: str = "time_s,accel_mps2") -> str:
    rows = [f"{-0.002 + i * 1e-4:.6f},{-100 * np.sin(i / 9):.4f}" for i in range(n)]
    return header + "\n" + "\n".join(rows) + "\n"


def _write(folder: Path, data: bytes, side: dict | None = None, name: str = "rec") -> Path:
    path = folder / f"{name}.csv"
    path.write_bytes(data)
    (folder / f"{name}.json").write_text(json.dumps(side or SIDE))
    return path


def test_quote_bounds_long_values():
    assert quote("abc") == "'abc'"
    long = quote("\x00" * 1_000_000)
    assert len(long) < 1200 and "more characters" in long


def test_latin1_header_and_stray_ff_byte_are_read_with_a_warning(tmp_path):
    text = _csv_text().replace("accel_mps2", "accel_mps2:Fahrzeugbeschleunigung_\u00e4")
    path = _write(tmp_path, text.encode("latin-1"))
    with pytest.warns(DataQualityWarning, match="not UTF-8"):
        rec = read_recording_csv(path)
    assert list(rec.channels) == ["Fahrzeugbeschleunigung_\u00e4"]
    stray = _csv_text().encode().replace(b"time_s", b"time_s\xff", 1)
    with pytest.warns(DataQualityWarning), pytest.raises(RecordingError):
        read_recording_csv(_write(tmp_path, stray, name="stray"))  # no time_s column, exit 2


def test_utf16_with_bom_is_decoded_and_without_bom_is_a_named_error(tmp_path):
    rec = read_recording_csv(_write(tmp_path, _csv_text().encode("utf-16")))
    assert rec.channels["accel"].n_samples == 60
    with pytest.raises(EncodingError, match="NUL"):
        read_recording_csv(_write(tmp_path, _csv_text().encode("utf-16-le"), name="nobom"))


@pytest.mark.parametrize("command", [calibrate, diagnose])
def test_non_utf8_csv_exits_2_or_runs_never_a_traceback(command, tmp_path, capsys):
    bad = _csv_text().encode().replace(b"\n0.000", b"\n0.000\xff", 1)
    path = _write(tmp_path, bad)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataQualityWarning)
        code = command([str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "not a number" in err and "Traceback" not in err


def test_csv_cut_mid_line_is_a_named_error(tmp_path):
    text = _csv_text(header="time_s,accel_mps2,accel_g:b").replace("\n", ",1.0\n")
    text = text.replace("accel_mps2,accel_g:b,1.0", "accel_mps2,accel_g:b")
    cut = text[: text.rstrip().rfind(",")]  # the last line loses its last field and newline
    with pytest.raises(TruncatedFileError, match="line 61 is cut short"):
        read_recording_csv(_write(tmp_path, cut.encode()))


def test_conflicting_speed_keys_are_an_error(tmp_path):
    side = {**SIDE, "impact_speed_kmh": 0.001}
    with pytest.raises(InvalidMetadataError, match="disagree"):
        read_recording_csv(_write(tmp_path, _csv_text().encode(), side))
    ok = {**SIDE, "impact_speed_kmh": 54.0}
    assert read_recording_csv(_write(tmp_path, _csv_text().encode(), ok, "ok")) is not None


def _copy_v10146(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def test_ev5_channel_cut_mid_line_names_the_line(v10146_path, tmp_path):
    folder = _copy_v10146(v10146_path, tmp_path / "v")
    chan = folder / "v10146.095"
    data = chan.read_bytes().rstrip(b"\n")
    chan.write_bytes(data[: data.rfind(b"\t")])  # last line: time only
    with pytest.raises(TruncatedFileError, match="cut short"):
        load_recording(folder, ["95"])


def test_ev5_header_with_megabytes_of_nul_prints_a_short_message(v10146_path, tmp_path, capsys):
    header = (v10146_path / "v10146.EV5").read_bytes()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("v10146.EV5", header + b"\x00" * 4_000_000)
        for f in sorted(v10146_path.glob("v10146.0*")):
            z.writestr(f.name, f.read_bytes())
    path = tmp_path / "nul.zip"
    path.write_bytes(buffer.getvalue())
    code = calibrate([str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and len(err) < 3000 and "Traceback" not in err


def test_all_numeric_fast_path_equals_the_string_path(tmp_path):
    text = _csv_text(200)
    fast = read_recording_csv(_write(tmp_path, text.encode(), name="fast"))
    slow_text = text.replace("\n", ",x\n").replace("accel_mps2,x", "accel_mps2,note", 1)
    with pytest.warns(DataQualityWarning, match="not a channel column"):
        slow = read_recording_csv(_write(tmp_path, slow_text.encode(), name="slow"))
    np.testing.assert_array_equal(fast.channels["accel"].values, slow.channels["accel"].values)


@pytest.mark.slow
def test_two_million_rows_need_a_few_times_the_file(tmp_path):
    import tracemalloc

    n = 2_000_000
    i = np.arange(n)
    rows = "\n".join(
        f"{t:.6f},{a:.1f}" for t, a in zip(i * 1e-6, -100 * np.sin(i / 5e4), strict=True)
    )
    path = _write(tmp_path, ("time_s,accel_mps2\n" + rows + "\n").encode(), name="big")
    size = path.stat().st_size
    tracemalloc.start()
    rec = read_recording_csv(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert rec.channels["accel"].n_samples == n
    assert peak < 4 * size, f"peak {peak / 1e6:.0f} MB for a {size / 1e6:.0f} MB file"


def test_csv_last_value_cut_with_every_field_warns(tmp_path):
    """A last line cut inside its last number, every field still there: a warning."""
    text = _csv_text()
    cut = text[:-3]  # '-26.9015\n' -> '-26.90': two digits and the line end gone
    with pytest.warns(PlausibilityWarning, match=r"line 61, the last, has no line end") as got:
        rec = read_recording_csv(_write(tmp_path, cut.encode()))
    assert "shorter than the line before" in str(got[0].message)
    assert rec.channels["accel"].n_samples == 60
    # complete but without the final line end (the lines before have one): warned too
    with pytest.warns(PlausibilityWarning, match="may be truncated") as got:
        read_recording_csv(_write(tmp_path, text.rstrip("\n").encode(), name="nonl"))
    assert "shorter" not in str(got[0].message)
    # CRLF line ends: the same rule
    with pytest.warns(PlausibilityWarning, match="no line end"):
        read_recording_csv(_write(tmp_path, cut.replace("\n", "\r\n").encode(), name="crlf"))
    # a file with its line end reads silently
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_recording_csv(_write(tmp_path, text.encode(), name="whole"))


def test_csv_cut_last_value_is_an_error_under_strict(tmp_path, capsys):
    path = _write(tmp_path, _csv_text()[:-3].encode())
    code = calibrate([str(path), "--strict", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "(--strict)" in err and "no line end" in err
    assert not (tmp_path / "out").exists()


def test_ev5_channel_without_final_line_end_warns(v10146_path, tmp_path):
    folder = _copy_v10146(v10146_path, tmp_path / "v")
    chan = folder / "v10146.095"
    data = chan.read_bytes().rstrip(b"\r\n")
    chan.write_bytes(data[:-2])  # the last value loses two characters, no line end
    with pytest.warns(PlausibilityWarning, match="channel 095.*no line end"):
        load_recording(folder, ["095"])
