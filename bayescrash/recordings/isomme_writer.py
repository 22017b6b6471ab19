"""Write a :class:`~bayescrash.recordings.Recording` as an ISO-MME folder or ``.zip``.

SI values with 17 significant digits; fields ISO-MME has no place for go into
``Comments :bayescrash.KEY=JSON`` lines. See docs/isomme.md#mapping-to-recording.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from collections.abc import Mapping
from pathlib import Path

from bayescrash.errors import RecordingError
from bayescrash.recordings.isomme import EXTRA_PREFIX
from bayescrash.recordings.recording import Channel, Recording

#: Quantity -> (ISO-MME unit written, ISO physical-dimension code).
ISO_QUANTITIES = {
    "acceleration": ("m/s**2", "AC"),
    "force": ("N", "FO"),
    "displacement": ("m", "DS"),
    "velocity": ("m/s", "VE"),
    "angular_velocity": ("rad/s", "AV"),
    "moment": ("Nm", "MO"),
    "angle": ("rad", "AN"),
}

#: Recording filter -> ISO code filter-class letter and ``Channel frequency class``.
FILTER_CODES = {
    "none": ("P", "NOVALUE"),
    "CFC60": ("D", "60"),
    "CFC180": ("C", "180"),
    "CFC600": ("B", "600"),
    "CFC1000": ("A", "1000"),
}

_ISO_CODE = re.compile(r"[0-9A-Z]{16}")


def _line(name: str, value: object) -> str:
    return f"{name:<28}:{value}"


def _extra(key: str, value: object) -> str:
    return _line("Comments", f"{EXTRA_PREFIX}{key}={json.dumps(value, ensure_ascii=False)}")


def iso_code(channel: Channel, filter_name: str) -> str:
    """A 16-character ISO channel code for ``channel``.

    The channel id is used when it already is one; otherwise the code is built
    from test object (``vehicle_no``), position (0 on the structure, else the
    attachment number), main location (``senloc``, 4 characters), fine locations
    ``0000``, fine location 3 ``00``, dimension (:data:`ISO_QUANTITIES`), direction
    (first letter of ``axis``) and filter class (:data:`FILTER_CODES`).
    """
    if _ISO_CODE.fullmatch(channel.id):
        return channel.id
    vehicle = str(channel.vehicle_no) if channel.vehicle_no in range(10) else "1"
    digits = re.sub(r"\D", "", channel.attachment)
    position = digits[-1] if digits else "0"
    location = (re.sub(r"[^0-9A-Z]", "", channel.senloc.upper()) + "0000")[:4]
    dimension = ISO_QUANTITIES.get(channel.quantity, ("", "00"))[1]
    direction = channel.axis[:1].upper() if channel.axis[:1].upper() in "XYZR" else "0"
    direction = direction or "0"
    letter = FILTER_CODES.get(filter_name, ("P", ""))[0]
    return f"{vehicle}{position}{location}0000{{fine3}}{dimension}{direction}{letter}"


def _unique_codes(recording: Recording) -> dict[str, str]:
    """Channel id -> unique ISO code (fine location 3 counts repeats: 00, 01, ...)."""
    codes: dict[str, str] = {}
    used: set[str] = set()
    for cid, channel in recording.channels.items():
        template = iso_code(channel, recording.metadata.filter)
        if "{fine3}" not in template:
            code = template
        else:
            code = next(
                c for n in range(100) if (c := template.format(fine3=f"{n:02d}")) not in used
            )
        if code in used:
            raise RecordingError(f"channel {cid}: ISO code {code} is used twice")
        used.add(code)
        codes[cid] = code
    return codes


def _mme_text(recording: Recording, test: str) -> str:
    meta = recording.metadata
    setup = meta.setup
    lines = [
        _line("Data format edition number", "1.6"),
        _line("Laboratory name", "NOVALUE"),
        _line("Test number", test),
        _line("Title", meta.title or "NOVALUE"),
        _line("Type of the test", (setup.stated_as if setup else "") or "NOVALUE"),
        _line("Number of test objects", 1),
        _line("Name of test object 1", meta.vehicle or "NOVALUE"),
        _line("Velocity test object 1", repr(float(meta.impact_speed_mps))),
        _line("Mass test object 1", repr(float(meta.test_mass_kg))),
        _line("Impact side test object 1", (setup.impact_side if setup else None) or "NOVALUE"),
        _line("Comments", "written by bayescrash; SI units"),
    ]
    extras: dict[str, object] = {
        "curb_mass_kg": meta.curb_mass_kg,
        "static_crush_mm": [float(x) for x in meta.static_crush_mm],
        "m1_kg": meta.m1_kg,
        "m2_kg": meta.m2_kg,
        "sensor_mass": dict(meta.sensor_mass)
        if isinstance(meta.sensor_mass, Mapping)
        else meta.sensor_mass,
        "filter": meta.filter,
        "setup": None if meta.setup is None else meta.setup.as_dict(),
    }
    lines += [_extra(k, v) for k, v in extras.items() if v is not None]
    return "\n".join(lines) + "\n"


def _channel_text(channel: Channel, code: str, filter_name: str) -> str:
    unit, _ = ISO_QUANTITIES.get(channel.quantity, (channel.si_units, "00"))
    lines = [
        _line("Channel code", code),
        _line("Laboratory channel code", channel.id),
        _line("Test object number", channel.vehicle_no if channel.vehicle_no is not None else 1),
        _line("Name of the channel", channel.location or channel.comment or channel.id),
        _line("Location", code[2:10]),
        _line("Direction", channel.axis[:1] or "NOVALUE"),
        _line("Channel frequency class", FILTER_CODES.get(filter_name, ("", "NOVALUE"))[1]),
        _line("Unit", unit),
        _line("Reference system", "NOVALUE"),
        _line("Time of first sample", repr(channel.t0_s)),
        _line("Sampling interval", repr(channel.dt_s)),
        _line("Number of samples", channel.n_samples),
    ]
    extras = {
        "id": channel.id,
        "source_units": channel.source_units,
        "location": channel.location,
        "senloc": channel.senloc,
        "axis": channel.axis,
        "comment": channel.comment,
        "valid_until_s": channel.valid_until_s,
        "primary": channel.primary,
        "vehicle_no": channel.vehicle_no,
        "attachment": channel.attachment,
    }
    lines += [_extra(k, v) for k, v in extras.items()]
    lines += [repr(float(v)) for v in channel.values]
    return "\n".join(lines) + "\n"


def _encode(text: str) -> bytes:
    """ISO 8859-1 when the text fits, else UTF-8 (the reader accepts both)."""
    try:
        return text.encode("latin-1")
    except UnicodeEncodeError:
        return text.encode("utf-8")


def write_isomme(recording: Recording, path: str | Path, test_number: str | None = None) -> Path:
    """Write ``recording`` as ISO-MME: a folder, or a zip when ``path`` ends in ``.zip``.

    Parameters
    ----------
    recording : Recording
        Recording to write (every loaded channel; header-only listings are not written).
    path : str or Path
        Folder to create (may exist and be empty) or ``*.zip`` file to create.
    test_number : str, optional
        File stem and ``Test number``; default ``recording.metadata.test_number``
        or ``"test"``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    RecordingError
        ``path`` is a non-empty folder or an existing file, or two channels map to
        the same ISO code.
    """
    path = Path(path)
    test = re.sub(r"[^\w.-]", "_", test_number or recording.metadata.test_number or "test")
    codes = _unique_codes(recording)
    filter_name = recording.metadata.filter
    files = {f"{test}.mme": _mme_text(recording, test)}
    chn = [_line("Data format edition number", "1.6"), _line("Number of channels", len(codes))]
    for n, (cid, channel) in enumerate(recording.channels.items(), start=1):
        name = channel.comment or channel.location or cid
        chn.append(_line(f"Name of channel {n:03d}", f"{codes[cid]} / {name}"))
        files[f"Channel/{test}.{n:03d}"] = _channel_text(channel, codes[cid], filter_name)
    files[f"Channel/{test}.chn"] = "\n".join(chn) + "\n"
    if path.suffix.lower() == ".zip":
        if path.exists():
            raise RecordingError(f"{path}: already exists; not overwritten")
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
            for name, text in files.items():
                archive.writestr(f"{test}/{name}", _encode(text))
        path.write_bytes(buffer.getvalue())
        return path
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise RecordingError(f"{path}: exists and is not an empty folder; not overwritten")
    (path / "Channel").mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (path / name).write_bytes(_encode(text))
    return path
