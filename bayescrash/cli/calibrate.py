"""``bayescrash calibrate`` (also ``python -m bayescrash.calibrate``): calibrate a recording.

See docs/conventions.md#commands.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import warnings
from pathlib import Path

from bayescrash.cli import runner
from bayescrash.cli.options import (
    add_channel_option,
    add_evidence_options,
    add_jobs_option,
    add_mass_option,
    add_recording_argument,
    add_resume_option,
    jobs,
    likelihood_config,
    with_masses,
)
from bayescrash.errors import BayescrashInputError, ConvergenceWarning

DEFAULT_OUT = Path("reports") / "calibrate"

EPILOG = textwrap.dedent(
    """\
    what it does:
      1. reads the recording and the chosen channels (each mapped to mass m1 or m2);
      2. filters model and data alike (CFC60 by default) and compares them every
         4 ms inside the fit window, and the velocity integrated from them every
         10 ms, with measured sensor noise plus a Gaussian-process model discrepancy
         (disc_sd_<ch>, disc_time_<ch>) per channel, and the static crush profile
         when the recording has one (see --noise, --no-velocity, --no-static-crush);
      3. fits k1, k2, c1, c2 by multi-start least squares (the paper's regression),
         shown beside the paper's published values;
      4. samples the posterior with emcee until {rule}
         (or a cap is hit: then it says NOT CONVERGED and summary.json has
         "converged": false);
      5. writes DIR/posterior.nc (ArviZ), DIR/summary.json (with ISO/TS 18571 ratings),
         figures and DIR/report.html (self-contained) with report.md.

    a killed run continues with the same command plus --resume (the sampler saves
    its state in DIR.checkpoint/ at every chunk; the result equals an uninterrupted
    run's with the same seed, sample for sample).

    examples:
      python -m bayescrash.calibrate
          the bundled default recording, default priors, into reports/calibrate/
      python -m bayescrash.calibrate ../shared/nhtsa/v10146 --channel 95:m1 --channel 93:m2
          the real NHTSA test 10146: engine (m1) and left rear seat crossmember (m2)
      python -m bayescrash.calibrate pulse.csv --prior weak_damping --seed 7 --out out/pulse
          a CSV recording (with pulse.json sidecar) under the paper's weak-damping priors

    exit status: 0 success, 2 bad input or usage, 1 any other failure.
    """
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (its help is the command's manual)."""
    from bayescrash.inference.convergence import RULE
    from bayescrash.inference.designs import DESIGNS
    from bayescrash.inference.observations import DEFAULT_WINDOW_S
    from bayescrash.model.physics import registered_names

    p = argparse.ArgumentParser(
        prog="python -m bayescrash.calibrate",
        description="Bayesian calibration of the two-mass crash model against a recording.",
        epilog=EPILOG.replace("{rule}", RULE.describe()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_recording_argument(
        p,
        "the bundled recording nhtsa-15005-reconstruction/recording.csv "
        "(env BAYESCRASH_DATA: a folder holding another nhtsa-15005-reconstruction/)",
    )
    add_channel_option(p, "fit")
    p.add_argument(
        "--prior",
        default="default",
        metavar="DESIGN",
        help=f"prior design: {', '.join(DESIGNS)} (default: default, weakly informative)",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder ({DEFAULT_OUT})")
    p.add_argument("--seed", type=int, default=0, help="random seed; same seed, same draws (0)")
    p.add_argument("--cfc", default="60", help="CFC filter for model and data: 60, 180, none (60)")
    p.add_argument(
        "--window",
        nargs=2,
        type=float,
        default=None,
        metavar=("START", "END"),
        help="fit window in s relative to first contact (default: "
        + " ".join(f"{t:g}" for t in DEFAULT_WINDOW_S)
        + ")",
    )
    p.add_argument(
        "--extension",
        action="append",
        default=[],
        metavar="NAME",
        help=f"add a physics extension, repeatable; known: {', '.join(registered_names())}",
    )
    p.add_argument("--max-steps", type=int, default=None, help="cap on sampler steps (20000)")
    p.add_argument(
        "--max-wall",
        type=float,
        default=None,
        help="cap on sampling time, s (600); read only at fixed step checkpoints, "
        "so the result stays a function of seed and step count",
    )
    p.add_argument("--walkers", type=int, default=None, help="emcee walkers (max(32, 4 n_dim))")
    add_jobs_option(p, "share the walkers of the MCMC run")
    add_mass_option(p)
    add_evidence_options(p)
    p.add_argument(
        "--quick",
        action="store_true",
        help="short capped run (at most 1500 steps, 30 s) for a first look; may not converge",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_resume_option(p)
    return p


def _resolve_recording(arg: str | None) -> Path:
    from bayescrash.resources import default_recording_path

    if arg is not None:
        path = Path(arg)
        if not path.exists():
            raise BayescrashInputError(f"{path}: no such file or folder")
        return path
    path = default_recording_path()
    if not path.exists():
        raise BayescrashInputError(
            f"the bundled default recording {path} does not exist yet; give a RECORDING "
            "(an EV5 folder or a CSV with its JSON sidecar)"
        )
    return path


def execute(args: argparse.Namespace, parser=None) -> int:
    """Run the calibration and write its outputs."""
    from bayescrash.inference.calibrate import QUICK_SETTINGS, calibrate
    from bayescrash.inference.designs import get_design
    from bayescrash.inference.observations import DEFAULT_WINDOW_S, parse_channel_spec
    from bayescrash.inference.sampler import SamplerSettings

    recording = _resolve_recording(args.recording)
    source = with_masses(recording, args.m1_kg)
    design = get_design(args.prior)
    for c in args.channel or []:
        parse_channel_spec(c)
    cfc = None if str(args.cfc).strip().lower() in ("none", "0") else args.cfc
    config = likelihood_config(args, cfc)
    base = QUICK_SETTINGS if args.quick else SamplerSettings()
    settings = SamplerSettings(
        n_walkers=args.walkers,
        chunk=base.chunk,
        min_steps=base.min_steps,
        max_steps=args.max_steps or base.max_steps,
        max_wall_s=args.max_wall or base.max_wall_s,
        jobs=jobs(args),
    )
    from bayescrash.cli.resume import discard_checkpoint, open_checkpoint

    folder = runner.output(args.out, args, [recording])
    checkpoint = open_checkpoint("calibrate", args.out, args, [recording]).sub("calibrate")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        result = calibrate(
            source,
            args.channel,
            design,
            args.extension,
            args.seed,
            config,
            tuple(args.window) if args.window else DEFAULT_WINDOW_S,
            settings,
            quick=args.quick,
            checkpoint=checkpoint,
        )
    for w in caught:
        if not issubclass(w.category, ConvergenceWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    paths = result.save(folder.stage)
    if not args.no_figures:
        from bayescrash.report.calibration import write_figures, write_report

        paths.update(write_figures(result, folder.stage))
        paths.update(write_report(result, paths, folder.stage, quick=args.quick))
    folder.commit()
    discard_checkpoint(args.out)
    _print_report(result, folder.finals(paths))
    return 0


def _print_report(result, paths: dict) -> None:
    s = result.summary
    print(
        f"calibration of {s['recording']} ({', '.join(c['name'] for c in s['channels'])}), "
        f"design {s['design']}, {s['wall_s']:.1f} s "
        f"({s['processes']} process{'es' if s['processes'] > 1 else ''} sharing the walkers)"
    )
    print(f"{'parameter':<14}{'mean':>14}{'sd':>12}{'q05':>14}{'q95':>14}")
    for name, v in {**s["parameters"], **s["noise_parameters"]}.items():
        print(f"{name:<14}{v['mean']:14.6g}{v['sd']:12.4g}{v['q05']:14.6g}{v['q95']:14.6g}")
    print("least squares vs the paper's published regression:")
    print(result.lsq.table())
    message = result.convergence.message()
    if s.get("stopped_by") == "max_wall_s":
        message += (
            f"\nstopped by the wall-clock cap (--max-wall) at {s['n_steps']} steps; "
            f"{s['reproduce']}"
        )
    if result.converged:
        print(message)
    else:
        bar = "!" * 78
        print(
            f"{bar}\n{message}\nThe posterior below is NOT reliable; rerun with a larger "
            f"--max-steps / --max-wall.\n{bar}",
            file=sys.stderr,
        )
    print(f"outputs in {Path(paths['summary']).parent}:")
    for key, path in paths.items():
        print(f"  {key:<28} {path}")


def main(argv: list[str] | None = None) -> int:
    """Run the command; returns the exit status (0, 2 bad input, 1 other failure)."""
    return runner.run("bayescrash calibrate", build_parser(), execute, argv)
