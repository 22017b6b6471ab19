"""``bayescrash fleet`` (also ``python -m bayescrash fleet``): many tests on Dask, one table."""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

from bayescrash.cli import runner

DEFAULT_OUT = Path("reports") / "fleet"

EPILOG = textwrap.dedent(
    """\
    what it does:
      1. finds the tests in INPUTS: recordings (EV5 folder or .zip, ISO-MME folder or
         .zip, NAME.csv with NAME.json), folders searched for recordings, list files
         (.txt/.list: one path per line, relative to the list file, # comments);
      2. skips every test whose OUT/tests/<test id>/done.json holds the content hash
         of its input files and of these settings (a rerun finishes only the rest);
      3. runs one task per remaining test on Dask: a local cluster of one
         single-threaded worker process per core by default (--workers N), or the
         cluster at --scheduler ADDRESS; a worker that dies mid-task is replaced and
         its test rescheduled, a task that raises is retried --retries times;
      4. after every finished test rewrites OUT/fleet.parquet and OUT/fleet.csv (one
         row per test; column "error" is empty when the test ran, else the error);
      5. writes OUT/posteriors.nc (calibrate: every posterior along a "test"
         dimension) and OUT/report.html (the fleet report, self-contained).

    examples:
      python -m bayescrash fleet data/concealed --task calibrate --quick --out reports/fl
          every CSV recording of a folder, short calibrations, on this machine's cores
      python -m bayescrash fleet tests.txt --task diagnose --workers 2
          the recordings listed in tests.txt, diagnosed on two local worker processes
      python -m bayescrash fleet /data/nhtsa/*.zip --scheduler tcp://head:8786
          NHTSA EV5 zips on a running cluster (dask scheduler / dask worker; the
          workers need bayescrash installed and the same paths: docs/fleet.md)

    exit status: 0 every test ran; 1 some test failed (its row has the error; the
    others are complete) or anything else failed; 2 bad input or usage.
    """
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (its help is the command's manual)."""
    from bayescrash.fleet.runner import DEFAULT_RETRIES
    from bayescrash.fleet.tasks import TASKS
    from bayescrash.inference.designs import DESIGNS

    p = argparse.ArgumentParser(
        prog="python -m bayescrash fleet",
        description="Calibrate or diagnose many crash tests on Dask; one table, resumable.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("inputs", nargs="+", metavar="INPUTS", help="recordings, folders, list files")
    p.add_argument("--task", choices=TASKS, default="calibrate", help="what to run (calibrate)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder ({DEFAULT_OUT})")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler to use")
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (one per core)"
    )
    p.add_argument(
        "--retries",
        type=int,
        default=DEFAULT_RETRIES,
        help=f"re-runs of a task that raised ({DEFAULT_RETRIES})",
    )
    p.add_argument(
        "--channel",
        action="append",
        metavar="ID[:MASS]",
        default=None,
        help="channel for every test, repeatable (default: each test's compartment X "
        "accelerometer)",
    )
    p.add_argument("--prior", default="default", help=f"calibrate: {', '.join(DESIGNS)}")
    p.add_argument("--seed", type=int, default=0, help="random seed of every test (0)")
    p.add_argument("--quick", action="store_true", help="calibrate: short capped runs")
    p.add_argument("--max-steps", type=int, default=None, help="calibrate: sampler step cap")
    p.add_argument("--max-wall", type=float, default=None, help="calibrate: sampling cap, s")
    p.add_argument("--no-report", action="store_true", help="no per-test or fleet report")
    p.add_argument(
        "--retry-failed", action="store_true", help="run again tests that failed on bad input"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def execute(args: argparse.Namespace, parser=None) -> int:
    """Run the fleet; 0 when every test ran, 1 when some failed."""
    from bayescrash.errors import BayescrashInputError
    from bayescrash.fleet.runner import run_fleet
    from bayescrash.report.fleet import write_fleet_report, write_test_report

    if args.workers is not None and args.workers < 1:
        raise BayescrashInputError("--workers must be at least 1")
    if args.retries < 0:
        raise BayescrashInputError("--retries must be >= 0")
    options = {"channels": args.channel, "seed": args.seed, "prior": args.prior}
    if args.task == "calibrate":
        options.update(quick=args.quick, max_steps=args.max_steps, max_wall_s=args.max_wall)
    result = run_fleet(
        args.inputs,
        args.task,
        args.out,
        options,
        scheduler=args.scheduler,
        workers=args.workers,
        retries=args.retries,
        reporter=None if args.no_report else write_test_report,
        fleet_reporter=None if args.no_report else write_fleet_report,
        progress=not args.no_progress,
        retry_failed=args.retry_failed,
    )
    n = len(result.rows)
    print(
        f"fleet of {n} tests: {result.n_run} run now, {result.n_skipped} already complete, "
        f"{result.n_failed} with an error"
    )
    for key, path in result.paths.items():
        print(f"  {key:<11} {path}")
    for row in result.rows:
        if row.get("error"):
            print(f"  FAILED {row['test_id']}: {row['error']}")
    return 1 if result.n_failed else 0


def main(argv: list[str] | None = None) -> int:
    """Run the command; returns the exit status (0, 2 bad input, 1 some test failed)."""
    return runner.run("bayescrash fleet", build_parser(), execute, argv)
