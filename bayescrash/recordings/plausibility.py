"""Plausibility checks of a crash recording before any fit.

Pure functions returning :class:`Finding` lists; :func:`check_recording` warns per
finding, or raises under ``strict``. See docs/reliability.md#plausibility-checks-and---strict.
"""

from __future__ import annotations

import re
import warnings
import weakref
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from bayescrash.errors import PlausibilityError, PlausibilityWarning
from bayescrash.recordings.recording import Channel, ImpactSetup, Recording, RecordingMetadata
from bayescrash.units import G0

#: Accepted range of the velocity change over the impact speed.
DV_RATIO_RANGE = (0.3, 2.5)
#: dv / v0 ranges that point to a unit error (g labelled m/s^2, m/s^2 labelled g).
G_AS_MPS2 = (0.04, 0.25)
MPS2_AS_G = (4.0, 25.0)
MAX_PEAK_G = 10_000.0
MASS_RANGE_KG = (50.0, 60_000.0)
MIN_SPEED_MPS = 1.0
CRUSH_RANGE_MM = (0.0, 2_500.0)
CLIP_MIN_S, CLIP_MIN_SAMPLES = 1e-3, 8
#: Test configurations (EV5 TSTCFN) the models describe: a vehicle driven into a barrier.
BARRIER_CONFIGURATIONS = frozenset({"VTB"})
#: Configuration codes that state nothing (unknown, not applicable, other): not judged.
UNSTATED_CODES = frozenset({"UNK", "NA", "OTH"})
#: Readable names of the configuration codes a finding may quote.
CONFIGURATION_LABELS = {
    "VTB": "vehicle into barrier",
    "VTV": "vehicle into vehicle",
    "ITV": "impactor into vehicle",
}
#: Barrier shapes (EV5 BARSHP) that are not a wall wider than the car.
POLE_SHAPES = frozenset({"POL"})
#: Largest impact angle or principal direction of force (degrees from head on) and
#: lateral offset (mm, about 5 % of a car's width) read as a head-on, centred impact.
ANGLE_TOL_DEG = 5.0
OFFSET_TOL_MM = 100.0
#: Words in a header's own description of the test (ImpactSetup.stated_as, e.g. ISO-MME
#: ``Type of the test``) that name a test the models are not built for: (what it is,
#: pattern, matched case-insensitively on word boundaries). "Full overlap" and "full
#: width" name nothing here.
STATED_TEST_WORDS: tuple[tuple[str, str], ...] = (
    ("a partial overlap", r"offset|(small|partial|moderate)[- ]overlap|odb|mpdb|[1-9]\d?\s*%"),
    ("a deformable barrier", r"deformable|odb|mpdb|pdb|honeycomb|ae-?mdb"),
    ("a pole", r"poles?"),
    ("an oblique impact", r"oblique|angled"),
    ("a side impact", r"side[- ](impact|crash|mdb|pole|barrier)|lateral[- ]impact"),
    ("a rear impact", r"rear[- ](impact|crash|end|mdb|barrier)"),
    (
        "a moving barrier or another vehicle",
        r"mpdb|ae-?mdb|mdb|(moving|mobile) barrier|car[- ]to[- ]car|vehicle[- ]to[- ]vehicle|c2c",
    ),
    ("a sled test", r"sled|sledge"),
    ("a component or pedestrian test", r"pedestrian|headform|legform|component|impactor"),
)
#: Impact sides (ImpactSetup.impact_side, ISO-MME ``Impact side test object 1``) that
#: are not the front; any other value is not judged.
NOT_FRONT_SIDES = frozenset({"LE", "LEFT", "RI", "RIGHT", "RE", "REAR", "BACK"})


@dataclass(frozen=True)
class Finding:
    """One implausibility: ``check`` names the rule, ``message`` the channel and range."""

    check: str
    message: str


def _span(chan: Channel, start: int = 0, stop: int | None = None) -> str:
    t = chan.time
    stop = chan.n_samples if stop is None else stop
    return f"t = {t[start]:.4g} .. {t[stop - 1]:.4g} s"


def velocity_change(chan: Channel) -> float:
    """``-integral of a dt`` (m/s) from first contact (t >= 0) to the channel's end."""
    t, a = chan.time, np.asarray(chan.values, dtype=float)
    keep = t >= 0.0
    if keep.sum() < 2:
        keep = np.ones_like(keep)
    with np.errstate(over="ignore", invalid="ignore"):
        return float(-np.sum(a[keep]) * chan.dt_s)


def check_velocity_change(chan: Channel, impact_speed_mps: float, where: str) -> list[Finding]:
    """Unit error, sign flip or a velocity change far from the impact speed."""
    dv = velocity_change(chan)
    with np.errstate(over="ignore", invalid="ignore"):
        peak = float(np.max(np.abs(chan.values))) if chan.n_samples else 0.0
    head = f"{where}: channel {chan.id} ({_span(chan)})"
    if not np.isfinite(dv) or not impact_speed_mps > 0:
        return [Finding("velocity_change", f"{head}: velocity change is not finite")]
    r = dv / impact_speed_mps
    said = f"velocity change {dv:.4g} m/s against an impact speed of {impact_speed_mps:.4g} m/s"
    if G_AS_MPS2[0] <= r <= G_AS_MPS2[1] and peak < 20 * G0:
        return [
            Finding(
                "units",
                f"{head}: {said} (ratio {r:.3g}, peak {peak:.3g} m/s^2): the values look "
                "like g labelled m/s^2 (use accel_g or YUNITS G'S)",
            )
        ]
    if MPS2_AS_G[0] <= r <= MPS2_AS_G[1]:
        return [
            Finding(
                "units",
                f"{head}: {said} (ratio {r:.3g}): the values look like m/s^2 labelled g "
                "(use accel_mps2)",
            )
        ]
    if r < -DV_RATIO_RANGE[0]:
        return [
            Finding(
                "sign",
                f"{head}: {said}: the pulse accelerates the car (ratio {r:.3g}); the sign "
                "looks flipped (deceleration must be negative, SAE J211 x forward)",
            )
        ]
    if not DV_RATIO_RANGE[0] <= r <= DV_RATIO_RANGE[1]:
        return [
            Finding(
                "velocity_change",
                f"{head}: {said} (ratio {r:.3g}, expected {DV_RATIO_RANGE[0]:g} .. "
                f"{DV_RATIO_RANGE[1]:g}): check the impact speed, the units and the channel",
            )
        ]
    return []


def check_magnitude(chan: Channel, where: str) -> list[Finding]:
    """A peak beyond anything a crash accelerometer records."""
    with np.errstate(over="ignore", invalid="ignore"):
        a = np.abs(np.asarray(chan.values, dtype=float))
    i = int(np.argmax(a)) if a.size else 0
    if a.size and a[i] > MAX_PEAK_G * G0:
        return [
            Finding(
                "magnitude",
                f"{where}: channel {chan.id} ({_span(chan, i, i + 1)}): peak {a[i]:.3g} m/s^2 "
                f"= {a[i] / G0:.3g} g exceeds {MAX_PEAK_G:g} g; check the units",
            )
        ]
    return []


def check_clipping(chan: Channel, where: str) -> list[Finding]:
    """The extreme value held flat (a sensor or recorder range) for >= 1 ms and 8 samples."""
    a = np.asarray(chan.values, dtype=float)
    if a.size < CLIP_MIN_SAMPLES:
        return []
    need = max(CLIP_MIN_SAMPLES, int(np.ceil(CLIP_MIN_S / chan.dt_s)))
    findings = []
    for extreme in (np.max(a), np.min(a)):
        if extreme == 0 or not np.isfinite(extreme):
            continue
        at = np.concatenate(([0], (a == extreme).astype(np.int8), [0]))
        edges = np.flatnonzero(np.diff(at))
        runs = list(zip(edges[::2], edges[1::2], strict=True))
        start, stop = max(runs, key=lambda r: r[1] - r[0])
        if stop - start >= need:
            findings.append(
                Finding(
                    "clipping",
                    f"{where}: channel {chan.id} ({_span(chan, start, stop)}): held at "
                    f"{extreme:.4g} for {stop - start} samples; the signal looks clipped at "
                    "the sensor range",
                )
            )
    return findings


def check_metadata(meta: RecordingMetadata, where: str) -> list[Finding]:
    """Test mass, impact speed and static crush inside physical ranges."""
    out = []
    lo, hi = MASS_RANGE_KG
    if not lo <= meta.test_mass_kg <= hi:
        out.append(
            Finding(
                "mass",
                f"{where}: test mass {meta.test_mass_kg:.4g} kg is outside {lo:g} .. {hi:g} kg",
            )
        )
    if meta.impact_speed_mps < MIN_SPEED_MPS:
        out.append(
            Finding(
                "speed",
                f"{where}: impact speed {meta.impact_speed_mps:.4g} m/s "
                f"({meta.impact_speed_mps * 3.6:.4g} km/h) is below {MIN_SPEED_MPS:g} m/s",
            )
        )
    crush = np.asarray(meta.static_crush_mm, dtype=float)
    lo, hi = CRUSH_RANGE_MM
    if crush.size and (np.any(crush < lo) or np.any(crush > hi)):
        out.append(
            Finding(
                "crush",
                f"{where}: static crush {crush.min():.4g} .. {crush.max():.4g} mm is outside "
                f"{lo:g} .. {hi:g} mm",
            )
        )
    return out


def _off_axis_deg(angle: float) -> float:
    """Distance of ``angle`` (degrees) from 0, modulo a full turn."""
    a = angle % 360.0
    return min(a, 360.0 - a)


def check_setup(setup: ImpactSetup | None, where: str) -> list[Finding]:
    """A header that describes anything but a head-on, full-width rigid-wall impact.

    The paper's model and every extension are a car against a rigid flat wall; a
    vehicle-to-vehicle, moving-barrier, pole, oblique or offset test, or a deformable
    barrier, puts physics in the recording that no candidate names
    (docs/reliability.md#the-test-setup). A field the header leaves blank is not judged.
    """
    if setup is None:
        return []
    out = []
    code = setup.configuration
    if code and code not in BARRIER_CONFIGURATIONS | UNSTATED_CODES:
        label = CONFIGURATION_LABELS.get(code)
        named = f"{code} ({label})" if label else code
        out.append(
            Finding(
                "setup",
                f"{where}: test configuration {named} is not a vehicle driven into a "
                "barrier; the models describe a car against a rigid wall",
            )
        )
    if setup.barrier_rigidity == "D":
        out.append(
            Finding(
                "setup",
                f"{where}: the barrier is deformable (BARRIG D"
                f"{', ' + setup.barrier_description if setup.barrier_description else ''}); "
                "the models take the wall as rigid, so the barrier's own crush and force "
                "law are folded into the car's",
            )
        )
    if setup.barrier_shape in POLE_SHAPES:
        out.append(
            Finding(
                "setup",
                f"{where}: the barrier is a pole (BARSHP {setup.barrier_shape}); the models "
                "describe a full-width wall",
            )
        )
    for name, angle in (("impact angle", setup.impact_angle_deg), ("PDOF", setup.pdof_deg)):
        if angle is not None and _off_axis_deg(angle) > ANGLE_TOL_DEG:
            out.append(
                Finding(
                    "setup",
                    f"{where}: {name} {angle:g} deg is not head on (more than "
                    f"{ANGLE_TOL_DEG:g} deg from 0); the models are one-dimensional along x",
                )
            )
    if setup.offset_mm is not None and abs(setup.offset_mm) > OFFSET_TOL_MM:
        out.append(
            Finding(
                "setup",
                f"{where}: impact offset {setup.offset_mm:g} mm (over {OFFSET_TOL_MM:g} mm): "
                "part of the front may miss the wall, which the full-width models do not describe",
            )
        )
    if setup.other_vehicle_speeds_kmh:
        speeds = ", ".join(f"{v:g}" for v in setup.other_vehicle_speeds_kmh)
        out.append(
            Finding(
                "setup",
                f"{where}: the header lists another vehicle (speed {speeds} km/h); "
                "the models have one car and a fixed wall",
            )
        )
    named = stated_test_kinds(setup.stated_as)
    if named:
        out.append(
            Finding(
                "setup",
                f"{where}: the header calls the test {setup.stated_as!r}, which names "
                f"{', '.join(named)}; the models describe a car against a rigid, "
                "full-width wall, head on",
            )
        )
    if setup.impact_side in NOT_FRONT_SIDES:
        out.append(
            Finding(
                "setup",
                f"{where}: the impact side of the tested car is {setup.impact_side}, not "
                "its front; the models describe a frontal impact",
            )
        )
    return out


def stated_test_kinds(text: str) -> list[str]:
    """What of :data:`STATED_TEST_WORDS` a header's description of the test names.

    ``"FRONTAL / ODB 40%"`` -> ``["a partial overlap", "a deformable barrier"]``;
    ``"Full width rigid barrier"`` -> ``[]``.
    """
    return [
        kind
        for kind, pattern in STATED_TEST_WORDS
        if re.search(rf"(?<![a-z0-9])(?:{pattern})(?![a-z0-9])", text, re.IGNORECASE)
    ]


def _checked(chan: Channel) -> bool:
    axis = (chan.axis or "").strip().upper()
    return chan.quantity == "acceleration" and (not axis or axis.startswith("X"))


def findings(
    recording: Recording, channels: Iterable[str] | None = None, metadata: bool = True
) -> list[Finding]:
    """Every finding of every check on ``recording`` (its X-axis acceleration channels).

    ``channels`` limits the channel checks (default: every channel); ``metadata=False``
    leaves out the checks of mass, speed, crush and the test setup.
    """
    meta = recording.metadata
    where = str(meta.source or meta.title or "recording")
    out = check_metadata(meta, where) + check_setup(meta.setup, where) if metadata else []
    ids = list(recording.channels) if channels is None else list(channels)
    for cid in ids:
        chan = recording.channels.get(cid)
        if chan is None or not _checked(chan):
            continue
        out += check_magnitude(chan, where)
        out += check_velocity_change(chan, meta.impact_speed_mps, where)
        out += check_clipping(chan, where)
    return out


def check_recording(
    recording: Recording,
    channels: Iterable[str] | None = None,
    strict: bool = False,
    metadata: bool = True,
    stacklevel: int = 2,
) -> list[Finding]:
    """Warn (:class:`PlausibilityWarning`) per finding, or raise on the first if ``strict``.

    Raises
    ------
    PlausibilityError
        ``strict`` and at least one finding.
    """
    found = findings(recording, channels, metadata)
    for f in found:
        if strict:
            raise PlausibilityError(f"{f.message} [{f.check}; --strict]")
        warnings.warn(f.message, PlausibilityWarning, stacklevel=stacklevel)
    return found


#: id(recording) -> the channel ids :func:`check_once` has checked (metadata: once per
#: object); an entry goes when its recording is garbage collected.
_CHECKED: dict[int, set[str]] = {}


def check_once(recording: Recording, channels: Iterable[str] | None = None) -> list[Finding]:
    """:func:`check_recording` for the channels of ``recording`` not checked before.

    The pipeline calls this for every recording it is given, read from a path or passed
    in as an object, so one recording used several times (a study's designs, a recording
    read and then passed on) warns once per finding. A check that raises (``--strict``)
    is not recorded.
    """
    ids = list(recording.channels) if channels is None else list(channels)
    done = _CHECKED.get(id(recording))
    todo = [c for c in ids if done is None or c not in done]
    if done is not None and not todo:
        return []
    found = check_recording(recording, todo, metadata=done is None, stacklevel=3)
    if done is None:
        done = _CHECKED[id(recording)] = set()
        weakref.finalize(recording, _CHECKED.pop, id(recording), None)
    done.update(todo)
    return found


def setup_record(meta: RecordingMetadata) -> dict | None:
    """``meta.setup`` for the JSON outputs, with ``findings``: its :func:`check_setup` messages.

    None when the recording states none (a CSV or ISO-MME recording without a ``setup``).
    """
    if meta.setup is None:
        return None
    where = str(meta.source or meta.title or "recording")
    return {**meta.setup.as_dict(), "findings": [f.message for f in check_setup(meta.setup, where)]}
