"""CSV recordings with a JSON sidecar (``NAME.csv`` + ``NAME.json``): read and write.

:func:`write_recording_csv` writes what the reader needs to round-trip a recording exactly.
See docs/conventions.md#csv-columns-and-sidecar-keys.
"""

from __future__ import annotations

import codecs
import csv
import io
import json
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bayescrash.errors import (
    EncodingError,
    InvalidMetadataError,
    MissingColumnError,
    NonFiniteSampleError,
    RecordingError,
    TimeAxisError,
    TruncatedFileError,
    UnknownChannelError,
    UnknownUnitsError,
)
from bayescrash.recordings import validation as val
from bayescrash.recordings.readers import NO, YES, RecordingReader, register_reader
from bayescrash.recordings.recording import (
    Channel,
    ChannelKey,
    ChannelListing,
    Recording,
    RecordingMetadata,
    key_list,
    match_channel_id,
)

COLUMN_KINDS = val.CSV_KINDS
_KIND_BY_SI = {info.si_units: kind for kind, (info, _) in reversed(COLUMN_KINDS.items())}
_CHANNEL_KEYS = ("source_units", "location", "senloc", "axis", "comment", "attachment")
_LISTING_KEYS = ("id", "description", "quantity", "units", "present", "status")


def _sidecar_path(csv_path: Path) -> Path:
    return csv_path.with_suffix(".json")


def _read_sidecar(csv_path: Path) -> dict[str, Any]:
    side = _sidecar_path(csv_path)
    if not side.is_file():
        raise InvalidMetadataError(
            f"{csv_path}: sidecar {side.name} not found; it must give test_mass_kg and "
            "impact_speed_mps or impact_speed_kmh"
        )
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InvalidMetadataError(f"{side}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InvalidMetadataError(f"{side}: must hold a JSON object")
    return {k: v for k, v in data.items() if v is not None}


def _optional_positive(side: dict[str, Any], key: str, where: str) -> float | None:
    return val.positive(side[key], key, where) if key in side else None


def _crush(value: object, where: str) -> np.ndarray:
    items = value if isinstance(value, list) else [value]
    return np.array([val.number(v, "static_crush_mm", where) for v in items])


def _metadata(side: dict[str, Any], where: str, csv_path: Path) -> RecordingMetadata:
    if "test_mass_kg" not in side:
        raise InvalidMetadataError(f"{where}: missing required key test_mass_kg")
    number = side.get("test_number")
    meta = RecordingMetadata(
        test_mass_kg=val.positive(side["test_mass_kg"], "test_mass_kg", where),
        impact_speed_mps=val.speed_from_keys(side, where),
        test_number=None if number is None else str(number),
        title=str(side.get("title", csv_path.stem)),
        vehicle=str(side.get("vehicle", "")),
        curb_mass_kg=_optional_positive(side, "curb_mass_kg", where),
        static_crush_mm=_crush(side.get("static_crush_mm", []), where),
        m1_kg=_optional_positive(side, "m1_kg", where),
        m2_kg=_optional_positive(side, "m2_kg", where),
        sensor_mass=val.normalize_sensor_mass(side.get("sensor_mass", "m2"), where),
        filter=val.normalize_filter(side.get("filter", "none"), where),
        source=str(side.get("source", csv_path)),
        setup=val.impact_setup(side["setup"], where) if "setup" in side else None,
    )
    val.validate_metadata(meta, where)
    return meta


def decode_text(data: bytes, where: str) -> str:
    """Decode a text file: UTF-8 (BOM optional), UTF-16 with a BOM, else cp1252/latin-1.

    Lab exports are often latin-1 or cp1252 text; those are read with a
    :class:`DataQualityWarning` naming the encoding used.

    Raises
    ------
    EncodingError
        UTF-16 text with a broken BOM or odd length, or NUL bytes in what should be text.
    """
    if data[:2] in (codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE):
        try:
            return data.decode("utf-16")
        except UnicodeDecodeError as exc:
            raise EncodingError(f"{where}: not valid UTF-16 text ({exc.reason})") from None
    nul = data.find(b"\x00")
    if nul >= 0:
        raise EncodingError(
            f"{where}: binary data (NUL byte at offset {nul}), not CSV text; "
            "UTF-16 text needs a byte-order mark"
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        first = exc.start
    for encoding in ("cp1252", "latin-1"):
        try:
            text = data.decode(encoding)
        except UnicodeDecodeError:
            continue
        val.warn_quality(
            f"{where}: not UTF-8 (byte {data[first]:#04x} at offset {first}); read as {encoding}"
        )
        return text
    raise EncodingError(f"{where}: cannot decode the text")  # pragma: no cover (latin-1)


def _read_table(path: Path) -> tuple[list[str], np.ndarray]:
    """Return header names and the cells: float64 when all are numbers, else stripped strings.

    Plain ASCII files are parsed from their bytes (no decoded copy is kept).
    """
    if not path.is_file():
        raise RecordingError(f"{path}: no such CSV file")
    data = path.read_bytes()
    ascii_ = data.isascii() and b"\x00" not in data
    text: str | bytes = data if ascii_ else decode_text(data, str(path))
    first = data.split(b"\n", 1)[0].decode("ascii") if ascii_ else text.split("\n", 1)[0]
    try:
        names = [n.strip() for n in next(csv.reader(io.StringIO(first)), [])]
    except csv.Error as exc:
        raise RecordingError(f"{path}: unreadable CSV header ({exc})") from None
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise RecordingError(f"{path}: duplicate column(s) {val.quote(', '.join(duplicates))}")
    _check_last_line(text, len(names), str(path))
    del data
    numeric = _numeric_table(text, names)
    if numeric is not None:
        return names, numeric
    source = io.BytesIO(text) if isinstance(text, bytes) else io.StringIO(text)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)  # data would be lost
            table = pd.read_csv(
                source, header=0, names=names, dtype=str, na_filter=False,
                keep_default_na=False, index_col=False, engine="c",
            )  # fmt: skip
    except pd.errors.ParserWarning:
        raise RecordingError(
            f"{path}: a data row has more fields than the header ({len(names)} columns)"
        ) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError, csv.Error) as exc:
        raise RecordingError(f"{path}: unreadable CSV ({val.quote(str(exc))})") from None
    cells = table.to_numpy(dtype=object)
    return names, np.char.strip(cells.astype(str)) if cells.size else cells.astype(str)


_FLOAT_KW = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def _numeric_table(text: str | bytes, names: list[str]) -> np.ndarray | None:
    """All cells as float64 (rows, columns) when every cell is a number, else None.

    The fast path for large files: no string cells are kept (a 10-million-row file
    needs a fraction of the memory of the string table). Anything unusual (an empty
    cell, text, NaN, a ragged row) returns None and the string path names the problem.
    ``text`` may be the file's bytes (plain ASCII), parsed without a decoded copy.
    """
    if len(names) < 2:
        return None
    source = io.BytesIO(text) if isinstance(text, bytes) else io.StringIO(text)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            table = pd.read_csv(
                source, header=0, names=names, dtype=np.float64, index_col=False,
                engine="c", na_filter=True, keep_default_na=False, na_values=[""], **_FLOAT_KW,
            )  # fmt: skip
    except (ValueError, TypeError, OverflowError, pd.errors.ParserError, Warning, csv.Error):
        return None
    values = table.to_numpy(dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != len(names) or np.isnan(values).any():
        return None
    return values


def _check_last_line(text: str | bytes, n_columns: int, where: str) -> None:
    """The last line of a file whose other lines end in a newline must end in one too.

    Without a line end, a last line with too few fields was cut: :class:`TruncatedFileError`.
    One with every field may have lost the end of its last value (``-12.5`` cut to
    ``-1``): a :class:`PlausibilityWarning` naming the line (an error with ``--strict``).
    """
    if isinstance(text, bytes):
        nl, ends, comma = b"\n", (b"\n", b"\r"), b","
    else:
        nl, ends, comma = "\n", ("\n", "\r"), ","
    if not text or text.endswith(ends) or n_columns < 2:
        return
    start = text.rfind(nl) + 1
    if start == 0:
        return  # only a header line
    last = text[start:]
    line_no = text.count(nl) + 1
    shown = last.decode("latin-1") if isinstance(last, bytes) else last
    if last.count(comma) < n_columns - 1:
        raise TruncatedFileError(
            f"{where}: line {line_no} is cut short ({last.count(comma) + 1} of {n_columns} "
            f"fields, no line end): {val.quote(shown)}; the file looks truncated"
        )
    prev_start = text.rfind(nl, 0, start - 1)  # -1: the line before is the header
    before = text[prev_start + 1 : start - 1]
    if isinstance(before, bytes):
        before = before.decode("latin-1")
    val.warn_truncated(where, line_no, shown, before if prev_start >= 0 else None, stacklevel=5)


def _channel_columns(names: list[str], where: str) -> list[tuple[int, str, str]]:
    """Recognised channel columns as ``(column index, channel id, kind)``."""
    columns = []
    for index, name in enumerate(names):
        if name == "time_s":
            continue
        kind, _, channel = name.partition(":")
        kind = kind.strip()
        if kind in COLUMN_KINDS:
            channel = channel.strip() if _ else kind.split("_")[0]
            if not channel:
                raise MissingColumnError(f"{where}: column {val.quote(name)} names no channel")
            columns.append((index, channel, kind))
        elif kind.startswith("accel"):
            raise UnknownUnitsError(
                f"{where}: column {val.quote(name)}: unknown acceleration units; "
                "use accel_mps2 or accel_g"
            )
        else:
            val.warn_quality(f"{where}: column {val.quote(name)} is not a channel column; ignored")
    ids = [c[1] for c in columns]
    repeated = sorted({i for i in ids if ids.count(i) > 1})
    if repeated:
        raise RecordingError(f"{where}: channel(s) {', '.join(repeated)} given twice")
    if not any(kind.startswith("accel") for _, _, kind in columns):
        raise MissingColumnError(
            f"{where}: no acceleration column (accel_mps2 or accel_g, optionally "
            f"':<channel>'); columns are {val.quote(', '.join(names))}"
        )
    return columns


def _parse_time(cells: np.ndarray, where: str) -> np.ndarray:
    if cells.dtype.kind == "f":  # the all-numeric fast path: no empty cells
        return np.ascontiguousarray(cells)
    empty = cells == ""
    if empty.any():
        row = int(np.flatnonzero(empty)[0])
        raise TimeAxisError(f"{where}: time_s is empty at data row {row + 1}")
    return _to_float(cells, where, "time_s")


def _to_float(cells: np.ndarray, where: str, column: str) -> np.ndarray:
    try:
        return np.fromiter(map(float, cells), dtype=np.float64, count=cells.size)
    except ValueError:
        for row, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                raise RecordingError(
                    f"{where}: column {val.quote(column)}: data row {row + 1} holds "
                    f"{val.quote(cell)}, not a number"
                ) from None
        raise


def _parse_values(cells: np.ndarray, time: np.ndarray, where: str, channel: str) -> np.ndarray:
    """Parse one channel column; trailing empty cells mean the channel ended."""
    if cells.dtype.kind == "f":  # the all-numeric fast path: every cell holds a number
        values = np.ascontiguousarray(cells)
        val.check_finite(values, time, where=where, channel=channel)
        if values.size < val.MIN_SAMPLES:
            raise TimeAxisError(f"{where}: channel {channel}: only {values.size} samples")
        return values
    filled = np.flatnonzero(cells != "")
    if filled.size == 0:
        raise MissingColumnError(f"{where}: channel {channel}: column holds no values")
    end = int(filled[-1]) + 1
    gaps = cells[:end] == ""
    if gaps.any():
        raise NonFiniteSampleError(
            f"{where}: channel {channel}: empty cells before its last value: "
            f"{val.describe_range(time[:end], gaps)}"
        )
    values = _to_float(cells[:end], where, channel)
    val.check_finite(values, time[:end], where=where, channel=channel)
    if end < val.MIN_SAMPLES:
        raise TimeAxisError(f"{where}: channel {channel}: only {end} samples")
    return values


def _time_axis(time: np.ndarray, side: dict[str, Any], where: str) -> tuple[float, float]:
    """Return ``(t0, dt)``: the sidecar's exact ``time`` if consistent, else fitted."""
    t0, dt = val.validate_time_axis(time, where=where, channel=None)
    stored = side.get("time")
    if not isinstance(stored, Mapping):
        return t0, dt
    try:
        t0, dt = float(stored["t0_s"]), float(stored["dt_s"])
    except (KeyError, TypeError, ValueError):
        raise InvalidMetadataError(f"{where}: 'time' must hold numbers t0_s and dt_s") from None
    what = f"sidecar time t0_s={t0!r}, dt_s={dt!r}"
    val.check_grid(time, t0, dt, where=where, channel=None, what=what)
    return t0, dt


_EXTRA_TYPES = {"valid_until_s": float, "primary": bool, "vehicle_no": int}


def _channel_extras(side: dict[str, Any], channel: str, where: str) -> dict[str, Any]:
    """Per-channel attributes stored by :func:`write_recording_csv` (``"channels"``)."""
    entry = side.get("channels", {})
    entry = entry.get(channel, {}) if isinstance(entry, Mapping) else {}
    types = {**dict.fromkeys(_CHANNEL_KEYS, str), **_EXTRA_TYPES}
    try:
        return {k: types[k](v) for k, v in dict(entry).items() if k in types and v is not None}
    except (TypeError, ValueError):
        raise InvalidMetadataError(f"{where}: bad 'channels' entry for {channel}") from None


def _build_channel(
    channel: str, kind: str, raw: np.ndarray, t0: float, dt: float, side: dict, where: str
) -> Channel:
    units, label = COLUMN_KINDS[kind]
    extras = {"source_units": label, **_channel_extras(side, channel, where)}
    until = extras.get("valid_until_s")
    if until is not None and t0 + dt * (raw.size - 1) > until + 1e-9:
        raw = val.limit_valid_time(raw, t0, dt, until, where=where, channel=channel)
    values = raw * units.factor if units.factor != 1.0 else raw
    return Channel(
        channel, values, t0, dt, quantity=units.quantity, si_units=units.si_units, **extras
    )


def _select(columns: list, keys: Iterable[ChannelKey] | None, where: str) -> list:
    if keys is None:
        return columns
    by_id = {c[1]: c for c in columns}
    chosen = [by_id.get(match_channel_id(k, by_id) or "", k) for k in key_list(keys)]
    for bad in (c for c in chosen if not isinstance(c, tuple)):
        raise UnknownChannelError(
            f"{where}: no channel {val.quote(bad)}; available: {', '.join(by_id)}"
        )
    return chosen


def _listings(side: dict[str, Any], channels: dict[str, Channel], where: str) -> tuple:
    if "listings" not in side:
        return tuple(
            ChannelListing(c.id, c.comment or c.location, c.quantity, c.source_units, True)
            for c in channels.values()
        )
    try:
        return tuple(
            ChannelListing(
                *(str(e[k]) for k in _LISTING_KEYS[:4]), bool(e["present"]), str(e["status"])
            )
            for e in side["listings"]
        )
    except (KeyError, TypeError):
        raise InvalidMetadataError(
            f"{where}: 'listings' must be a list of objects with {', '.join(_LISTING_KEYS)}"
        ) from None


def read_recording_csv(path: str | Path, channels: Iterable[ChannelKey] | None = None) -> Recording:
    """Read ``NAME.csv`` and its sidecar ``NAME.json``.

    Parameters
    ----------
    path : str or Path
        The CSV file; ``NAME.json`` beside it is required.
    channels : iterable of str, optional
        Channel ids to load (default: all channel columns, in column order).

    Returns
    -------
    Recording
        Channels in SI units (m/s^2 for accelerations); time axis from ``time_s``.

    Raises
    ------
    MissingColumnError, TimeAxisError, NonFiniteSampleError, UnknownUnitsError,
    UnknownChannelError, InvalidMetadataError
        Bad input; the message names file, channel and where.
    """
    path = Path(path)
    where = str(path)
    names, cells = _read_table(path)
    side = _read_sidecar(path)
    meta = _metadata(side, str(_sidecar_path(path)), path)
    if "time_s" not in names:
        raise MissingColumnError(
            f"{where}: no time_s column; columns are {val.quote(', '.join(names))}"
        )
    columns = _channel_columns(names, where)
    val.check_sensor_mass_keys(meta, [c[1] for c in columns], str(_sidecar_path(path)))
    time = _parse_time(cells[:, names.index("time_s")], where)
    t0, dt = _time_axis(time, side, where)
    loaded = {}
    for index, channel, kind in _select(columns, channels, where):
        raw = _parse_values(cells[:, index], time, where, channel)
        loaded[channel] = _build_channel(channel, kind, raw, t0, dt, side, where)
    return Recording(loaded, meta, _listings(side, loaded, where))


def _column_name(chan: Channel, where: str) -> str:
    kind = _KIND_BY_SI.get(chan.si_units)
    if kind is None:
        raise UnknownUnitsError(f"{where}: channel {chan.id}: cannot store {chan.si_units!r}")
    return kind if chan.id == kind.split("_")[0] else f"{kind}:{chan.id}"


def _sidecar(recording: Recording, t0: float, dt: float) -> dict[str, Any]:
    meta = recording.metadata
    side: dict[str, Any] = {
        "test_mass_kg": meta.test_mass_kg,
        "impact_speed_mps": meta.impact_speed_mps,
        "m1_kg": meta.m1_kg,
        "m2_kg": meta.m2_kg,
        "sensor_mass": meta.sensor_mass
        if isinstance(meta.sensor_mass, str)
        else {**meta.sensor_mass},
        "static_crush_mm": meta.static_crush_mm.tolist(),
        "filter": meta.filter,
        "title": meta.title,
        "source": meta.source,
        "test_number": meta.test_number,
        "vehicle": meta.vehicle,
        "curb_mass_kg": meta.curb_mass_kg,
        "setup": None if meta.setup is None else meta.setup.as_dict(),
        "time": {"t0_s": t0, "dt_s": dt},
        "channels": {
            c.id: {k: getattr(c, k) for k in (*_CHANNEL_KEYS, "valid_until_s", "primary")}
            | {"vehicle_no": c.vehicle_no, "quantity": c.quantity, "si_units": c.si_units}
            for c in recording.channels.values()
        },
        "listings": [{k: getattr(e, k) for k in _LISTING_KEYS} for e in recording.listings],
    }
    return {k: v for k, v in side.items() if v is not None}


def write_recording_csv(recording: Recording, path: str | Path) -> tuple[Path, Path]:
    """Write ``recording`` as ``NAME.csv`` + ``NAME.json`` that read back identically.

    Values and times are written with ``repr`` (shortest exact round-trip form), so
    :func:`read_recording_csv` returns bit-identical arrays, the same channel ids,
    time axis, metadata and listings. Accelerations are written in m/s^2.

    Parameters
    ----------
    recording : Recording
        All channels must share ``t0_s`` and ``dt_s`` (they may differ in length;
        shorter ones get trailing empty cells) and one must be an acceleration.
    path : str or Path
        ``NAME.csv`` (``.csv`` is appended when missing).

    Returns
    -------
    tuple of Path
        The CSV and JSON paths written.
    """
    path = Path(path)
    if path.suffix.lower() != ".csv":
        path = path.with_name(path.name + ".csv")
    chans = list(recording.channels.values())
    t0, dt = chans[0].t0_s, chans[0].dt_s
    if any(c.t0_s != t0 or c.dt_s != dt for c in chans):
        raise RecordingError(
            f"{path}: channels have different time axes; write them separately "
            "(Recording.with_channels)"
        )
    if not any(c.quantity == "acceleration" for c in chans):
        raise RecordingError(f"{path}: a CSV recording needs an acceleration channel")
    n = max(c.n_samples for c in chans)
    header = ["time_s", *(_column_name(c, str(path)) for c in chans)]
    times = [repr(t) for t in (t0 + dt * np.arange(n)).tolist()]
    cols = [[repr(v) for v in c.values.tolist()] + [""] * (n - c.n_samples) for c in chans]
    with path.open("w", newline="", encoding="utf-8") as handle:
        csv.writer(handle, lineterminator="\n").writerow(header)
        handle.writelines(",".join(row) + "\n" for row in zip(times, *cols, strict=True))
    side_path = _sidecar_path(path)
    side = _sidecar(recording, t0, dt)
    side_path.write_text(json.dumps(side, indent=2) + "\n", encoding="utf-8")
    return path, side_path


register_reader(
    RecordingReader(
        "csv",
        "a NAME.csv with its NAME.json sidecar",
        "the channel name of its column (accel_mps2:<name>, accel_g:<name>)",
        lambda path: YES if path.suffix.lower() == ".csv" and path.is_file() else NO,
        read_recording_csv,
    )
)
