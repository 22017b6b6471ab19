"""``bayescrash diagnose`` (also ``python -m bayescrash.diagnose``): explain mismatch.

Calibrates the paper's linear model to a recording, finds the time windows where
the recording leaves the model beyond its noise, tries every physics extension
in the registry and every pair of them, names those whose Laplace evidence (summed
over their posterior modes) clears the bar (or ``none``), refits with them and
reports what they predict.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from bayescrash.cli import runner
from bayescrash.cli.options import (
    add_channel_option,
    add_evidence_options,
    add_jobs_option,
    add_recording_argument,
    jobs,
    likelihood_config,
)
from bayescrash.errors import BayescrashInputError

if TYPE_CHECKING:
    from bayescrash.recordings import Recording

EPILOG = """\
examples:
  python -m bayescrash.diagnose data/concealed/concealed_001.csv
  python -m bayescrash.diagnose ../shared/nhtsa/v10146 --channel 95:m1 --channel 93:m2
  python -m bayescrash.diagnose my_test.csv --out reports/my_test --seed 3
  python -m bayescrash.diagnose ../shared/nhtsa/v10146 --channel 95:m1 --channel 93:m2 \
      --final-steps 8000     # for a design review: run the reported model to convergence

The verdict, located windows, candidate ranking, fitted parameters and predictions
go to DIR/diagnosis.json (schema in docs/conventions.md); DIR/report.html and report.md
show them with figures. Exit status: 0 success, 2 bad input, 1 anything else.
"""


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser (also used for --help)."""
    parser = argparse.ArgumentParser(
        prog="python -m bayescrash.diagnose",
        description=__doc__.split("\n\n")[1].replace("\n", " "),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_recording_argument(parser)
    add_channel_option(parser)
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default reports/diagnose/<recording name>)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--final-steps",
        type=int,
        default=None,
        metavar="N",
        help="cap on the reported model's emcee run (default 2400; at least 800). The run "
        "stops earlier once the convergence rule holds; the default often stops at the "
        "cap (the verdict does not depend on it, the intervals do): v10146 with channels "
        "95:m1 and 93:m2 meets the rule at 6,000-7,200 steps",
    )
    add_jobs_option(
        parser,
        "fit the candidates and the pairs of mechanisms at their modes and share the "
        "walkers of each MCMC run",
    )
    add_evidence_options(parser)
    parser.add_argument(
        "--contact-bound",
        action="store_true",
        help="bound first contact (a time offset) by when the recording leaves its "
        "pre-contact noise, plus 1 ms: a car cannot decelerate before it touches the "
        "barrier. Off by default: the offset is the model's stand-in for the slow onset "
        "of a real front, and bounding it worsened the predicted barrier force on "
        "simulated realistic cars (median peak error 9%% -> 24%%; 8.8%% -> 14.2%% since "
        "the soft front, while the crush coverage rose)",
    )
    parser.add_argument("--no-report", action="store_true", help="write only diagnosis.json")
    return parser


def final_caps(max_steps: int):
    """:data:`~bayescrash.diagnosis.run.POSTERIOR_SETTINGS` with another step cap."""
    from dataclasses import replace

    from bayescrash.diagnosis.run import POSTERIOR_SETTINGS

    if max_steps < POSTERIOR_SETTINGS.min_steps:
        raise BayescrashInputError(
            f"--final-steps must be at least {POSTERIOR_SETTINGS.min_steps} (the run's first "
            f"convergence check), got {max_steps}"
        )
    return replace(POSTERIOR_SETTINGS, max_steps=max_steps)


def execute(args: argparse.Namespace, parser=None) -> int:
    """Run the diagnosis and write ``diagnosis.json`` (and the report)."""
    from bayescrash.diagnosis.run import diagnose_recording
    from bayescrash.jsonutil import to_jsonable
    from bayescrash.report.diagnosis import write_report

    path = Path(args.recording)
    out = args.out or Path("reports") / "diagnose" / path.stem
    if not path.exists():
        raise BayescrashInputError(f"recording not found: {path}")
    caps = {} if args.final_steps is None else {"posterior": final_caps(args.final_steps)}
    n_jobs = jobs(args)
    folder = runner.output(out, args, [path])
    result = diagnose_recording(
        path,
        args.channel,
        seed=args.seed,
        config=likelihood_config(args),
        progress=runner.progress,
        jobs=n_jobs,
        contact_bound=args.contact_bound,
        **caps,
    )
    summary = to_jsonable(result.to_json())
    (folder.stage / "diagnosis.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not args.no_report:
        write_report(result, summary, folder.stage)
    folder.commit()
    print(f"verdict: {summary['verdict']}  ({summary['wall_s']:.0f} s)")
    print(summary["explanation"])
    if not summary["converged"]:
        s = summary["extended"]["sampling"]
        print(
            f"WARNING: reported model {summary['extended']['model']}: {s['message']} "
            f"({s['stopped_by']}); its intervals are indicative (the verdict rests on the "
            "modes' evidence, not on these draws)."
        )
    if not args.channel:  # the default loads every channel: the diagnosis's recording
        _hint_both_masses(result.recording)
    print(f"diagnosis written to {out / 'diagnosis.json'}")
    if not args.no_report:
        print(f"report: {out / 'report.html'}")
    return 0


def _hint_both_masses(recording: Recording) -> None:
    """Say so when the recording has an engine accelerometer the default left out."""
    from bayescrash.inference.observations import both_masses_suggestion

    choice = both_masses_suggestion(recording)
    if choice:
        flags = " ".join(f"--channel {c}" for c in choice)
        print(
            f"hint: this recording also has an engine accelerometer; {flags} fits both "
            "masses, which on simulated cars names plastic unloading where the compartment "
            "alone does not and predicts the barrier force closer (docs/diagnosis.md)"
        )


def main(argv: list[str] | None = None) -> int:
    """Run the command; returns the exit status (0, 2 bad input, 1 other failure)."""
    return runner.run("bayescrash diagnose", build_parser(), execute, argv)
