"""Arguments several commands share; their help is generated from the registries.

See docs/reliability.md#option-ranges-checked-before-any-computation-exit-2.
"""

from __future__ import annotations

import argparse

from bayescrash.recordings.readers import channel_help, recording_help


def add_recording_argument(parser: argparse.ArgumentParser, default_help: str = "") -> None:
    """The positional RECORDING (optional when ``default_help`` says what the default is)."""
    kwargs = {"nargs": "?", "default": None} if default_help else {}
    parser.add_argument(
        "recording",
        help=f"{recording_help()}{'; default: ' + default_help if default_help else ''}",
        **kwargs,
    )


def add_channel_option(parser: argparse.ArgumentParser, verb: str = "use") -> None:
    """``--channel ID[:MASS]`` (repeatable)."""
    parser.add_argument(
        "--channel",
        action="append",
        metavar="ID[:MASS]",
        default=None,
        help=f"channel to {verb}, repeatable; ID by format ({channel_help()}); MASS is m1 "
        "(front/engine) or m2 (compartment). Default mass: EV5 SENLOC ENGN -> m1, other "
        "locations -> m2; CSV: the sidecar's sensor_mass. `barrier` is the barrier's total "
        "force (the sum of its X load cells, EV5 vehicle 0), fitted as the acceleration of "
        "the car's centre of mass. Default channel: a primary X accelerometer of the "
        "compartment (a sensor on the engine, brakes, wheels, radiator or bumper only when "
        "there is nothing else)",
    )


def add_resume_option(parser: argparse.ArgumentParser) -> None:
    """``--resume``: continue a killed run from its checkpoint folder ``OUT.checkpoint/``."""
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue a killed run from its checkpoint, the folder DIR.checkpoint/ beside "
        "--out DIR (written at every sampler chunk, deleted after a successful save); the "
        "result equals "
        "an uninterrupted run's with the same seed, sample for sample. Give the same "
        "recording and options (--max-wall, --jobs, --no-figures and --strict may differ); a "
        "checkpoint of another problem is refused (exit status 2); without a checkpoint "
        "the run starts from scratch with a notice. Without --resume a leftover checkpoint "
        "is discarded",
    )


def add_mass_option(parser: argparse.ArgumentParser) -> None:
    """``--m1-kg``: the front mass, replacing the recording's (or the default split)."""
    parser.add_argument(
        "--m1-kg",
        type=float,
        default=None,
        metavar="KG",
        help="mass m1 in kg (m2 is the test mass less it); default: the recording's m1_kg, "
        "else a quarter of the test mass. With --extension rail_load_path m1 is the engine "
        "and gearbox (about an eighth of a sedan)",
    )


def with_masses(recording, m1_kg: float | None):
    """``recording`` loaded, with ``m1_kg`` (and ``m2_kg`` the rest) in its metadata.

    Returns the path unchanged when ``m1_kg`` is None.

    Raises
    ------
    OptionRangeError
        When ``m1_kg`` is not strictly between 0 and the test mass.
    """
    if m1_kg is None:
        return recording
    from bayescrash.errors import OptionRangeError
    from bayescrash.recordings import load_recording

    rec = load_recording(recording)
    total = rec.metadata.test_mass_kg
    if not 0.0 < m1_kg < total:
        raise OptionRangeError(
            f"--m1-kg must lie strictly between 0 and the test mass {total:g} kg, got {m1_kg:g}"
        )
    return rec.with_masses(m1_kg, total - m1_kg)


#: SAE J211 channel frequency classes accepted by ``--cfc`` (and ``none``).
CFC_CLASSES = (60, 180, 600, 1000)
SEED_MAX = 2**32 - 1


def add_evidence_options(parser: argparse.ArgumentParser) -> None:
    """``--noise``, ``--no-velocity``, ``--no-static-crush``, ``--no-front-bound``: what the
    likelihood uses."""
    from bayescrash.inference.likelihood import LikelihoodConfig
    from bayescrash.inference.noise import get_noise_model, noise_model_names

    default = LikelihoodConfig().noise
    parser.add_argument(
        "--noise",
        choices=noise_model_names(),
        default=default,
        help="residual model: "
        + "; ".join(f"{n}: {get_noise_model(n).description}" for n in noise_model_names())
        + f" (default {default})",
    )
    parser.add_argument(
        "--no-velocity",
        action="store_true",
        help="leave out the velocity integrated from each channel (used by default with "
        "--noise gp, so rebound and crush history count)",
    )
    parser.add_argument(
        "--no-static-crush",
        action="store_true",
        help="leave out the recording's static crush profile (DPD), e.g. to predict it",
    )
    parser.add_argument(
        "--no-front-bound",
        action="store_true",
        help="leave out the bound on the model front mass's CFC60 peak deceleration "
        "from 10 ms after contact (150 g, then a half-normal of 25 g: what an engine "
        "channel reaches; prior knowledge, not data; "
        "docs/calibration.md#likelihood-honest-spreads, item 7)",
    )


def likelihood_config(args: argparse.Namespace, cfc="60"):
    """The :class:`LikelihoodConfig` of the evidence options."""
    from bayescrash.inference.likelihood import LikelihoodConfig

    return LikelihoodConfig(
        cfc=cfc,
        noise=args.noise,
        velocity=False if args.no_velocity else None,
        static_crush=not args.no_static_crush,
        front_decel_bound=not args.no_front_bound,
    )


def check_option_ranges(args: argparse.Namespace) -> None:
    """Check every shared option's range before any computation (exit 2 on failure).

    Checks ``--seed`` (0..2**32-1), ``--cfc`` (a J211 class or ``none``), ``--max-steps``
    (at least 2), ``--max-wall`` (> 0), ``--walkers`` (at least 4), ``--jobs`` and
    ``--limit`` (at least 1) and ``--out`` (not a file, writable), whichever the
    command has.

    Raises
    ------
    OptionRangeError, OutputFolderError
    """
    import math

    from bayescrash.cli.outputs import check_out_dir
    from bayescrash.errors import OptionRangeError

    seed = getattr(args, "seed", None)
    if seed is not None and not 0 <= seed <= SEED_MAX:
        raise OptionRangeError(f"--seed must be an integer from 0 to {SEED_MAX}, got {seed}")
    cfc = getattr(args, "cfc", None)
    if cfc is not None:
        from bayescrash.errors import InvalidParameterError
        from bayescrash.signal import parse_cfc

        try:
            number = parse_cfc(str(cfc))
        except InvalidParameterError:
            number = -1
        if number is not None and number not in CFC_CLASSES:
            raise OptionRangeError(
                f"--cfc must be one of the SAE J211 classes "
                f"{', '.join(map(str, CFC_CLASSES))} or none, got {cfc!r}"
            )
    for name, low in (("max_steps", 2), ("walkers", 4), ("jobs", 1), ("limit", 1)):
        value = getattr(args, name, None)
        if value is not None and value < low:
            flag = "--" + name.replace("_", "-")
            raise OptionRangeError(f"{flag} must be at least {low}, got {value}")
    wall = getattr(args, "max_wall", None)
    if wall is not None and not (math.isfinite(wall) and wall > 0):
        raise OptionRangeError(f"--max-wall must be a positive number of seconds, got {wall}")
    window = getattr(args, "window", None)
    if window is not None and not all(math.isfinite(w) for w in window):
        raise OptionRangeError(f"--window must be two finite numbers, got {window}")
    out = getattr(args, "out", None)
    if out is not None:
        check_out_dir(out)


def add_jobs_option(parser: argparse.ArgumentParser, shares: str) -> None:
    """``--jobs N``: processes for one run (default :func:`usable_cores`); see :func:`jobs`."""
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help=f"most processes that {shares} (default: every core this process may use, "
        f"{usable_cores()} here; a cheap density keeps one, where its first calls "
        "find that faster); the results are the same for any N",
    )


def jobs(args: argparse.Namespace) -> int:
    """The ``--jobs`` of ``args``, default every usable core.

    Its range is checked by :func:`check_option_ranges` before the command runs.
    """
    return usable_cores() if args.jobs is None else args.jobs


def usable_cores() -> int:
    """Cores this process may run on (the default of ``--jobs`` where it fits one recording)."""
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
