"""``bayescrash concealed [SET_DIR]`` (also ``python -m bayescrash.study concealed``).

Diagnoses every recording of a concealed-effect set that has a ``*.truth.json``
sidecar and scores the verdicts against them (docs/diagnosis.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bayescrash.cli import runner
from bayescrash.cli.options import add_jobs_option, jobs
from bayescrash.diagnosis.concealed import CHANNEL_SELECTIONS

#: The study name that selects this command under ``bayescrash study``.
NAME = "concealed"
#: Default set folder, relative to the working directory (the repository's set).
DEFAULT_SET = Path("data") / "concealed"


#: What ``--jobs`` does in the concealed study.
JOBS_HELP = "diagnose the recordings side by side, one recording each"


def add_options(group) -> None:
    """Options of the concealed study (shared with ``bayescrash study concealed``)."""
    group.add_argument("--limit", type=int, default=None, help="only the first N recordings")
    group.add_argument(
        "--first-step-only",
        action="store_true",
        help="skip the second step, which weighs every pair of mechanisms "
        "(implies --short-final; fastest)",
    )
    group.add_argument(
        "--channels",
        choices=CHANNEL_SELECTIONS,
        default="all",
        help="diagnose on every accelerometer the sidecar's sensor_mass table maps to a "
        "mass (default; a recording with one mass for all channels uses its primary "
        "accelerometer) or on the primary accelerometer only (faster, sees less)",
    )
    group.add_argument(
        "--contact-bound",
        action="store_true",
        help="bound first contact by when each recording leaves its pre-contact noise, "
        "plus 1 ms, as diagnose --contact-bound does (off by default, as there)",
    )
    group.add_argument(
        "--short-final",
        action="store_true",
        help="sample each reported model with the short scoring run (750 steps) instead of "
        "2400: verdicts are the same, the reported posteriors coarser",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (its help is the command's manual)."""
    p = argparse.ArgumentParser(
        prog="bayescrash concealed",
        description="Diagnose every concealed-effect recording and score the verdicts "
        "against the truth files (confusion matrix, accuracy, false alarms, coverage).",
    )
    p.add_argument(
        "set_dir", nargs="?", type=Path, metavar="SET_DIR", help=f"the set ({DEFAULT_SET})"
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (reports/concealed)")
    p.add_argument("--seed", type=int, default=0, help="random seed (0)")
    add_jobs_option(p, JOBS_HELP)
    add_options(p)
    return p


def execute(args, parser=None) -> int:
    """Run the scoring; prints the confusion matrix."""
    from bayescrash.diagnosis.concealed import confusion_markdown, run_concealed
    from bayescrash.diagnosis.fitting import SCORING_SETTINGS

    set_dir = args.set_dir or DEFAULT_SET
    out = args.out or Path("reports") / NAME
    folder = runner.output(out, args, [set_dir])
    scores = run_concealed(
        set_dir,
        folder.stage,
        args.seed,
        jobs(args),
        args.limit,
        pairs=not args.first_step_only,
        posterior=SCORING_SETTINGS if (args.first_step_only or args.short_final) else None,
        channels=args.channels,
        contact_bound=args.contact_bound,
    )
    from bayescrash.report.concealed import write_concealed_report

    write_concealed_report(scores, folder.stage)
    folder.commit()
    print(confusion_markdown(scores))
    print(f"concealed study written to {out / 'summary.json'} ({scores['wall_s']:.0f} s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit status 0 / 2 / 1."""
    return runner.run("bayescrash concealed", build_parser(), execute, argv)
