"""``bayescrash study NAME`` (also ``python -m bayescrash.study NAME``): run a study.

See docs/studies.md#the-bundled-studies.
"""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

import numpy as np

from bayescrash.cli import concealed, runner
from bayescrash.cli.options import add_jobs_option, add_resume_option, jobs

EPILOG = textwrap.dedent(
    """\
    what it does (kind = "designs", e.g. damping, stiffness, v10146):
      1. loads the study's recording (default: the bundled reconstruction of NHTSA
         test 15005, data/nhtsa-15005-reconstruction/recording.csv; or an EV5 test
         such as ../shared/nhtsa/v10146) and maps its channels to the masses m1 / m2;
      2. baseline + changes ([changes]): calibrates the car once (default priors and
         likelihood), then evaluates each design as a change of that calibrated car
         (c1 x 3.76 +/- 10%, 64 km/h, +150 kg, ...) on common posterior and restraint
         draws: paired differences of every load with P(improvement), and how much
         of each load's spread comes from the car and how much from the restraint;
      3. the seed paper's literal comparison ([designs]): for each design, calibrates
         k1, k2, c1, c2 under the design's prior, then pushes prior draws (the
         paper's Monte Carlo) and posterior draws to pulse metrics and occupant loads
         (OLC, restrained-occupant chest peak and 3 ms clip);
      4. writes report.html (self-contained), report.md, summary.json, CSV tables,
         posterior NetCDF files and PNG figures into reports/<study>/.
    kind = "sweep" (damping_sweep, stiffness_sweep) calibrates once and sweeps one or
    two design factors over a grid, each point on the same draws.
    kind = "paper" replays the seed paper's chain (Table 1, the 70-140 ms mean,
    Figure 4, the regression, Tables 2 and 3) with our numbers beside the paper's.

    a killed study continues with the same command plus --resume: each design's
    sampler saves its state in DIR.checkpoint/ (finished designs are not sampled again).

    examples:
      python -m bayescrash.study damping            weak vs strong damping (main study)
      python -m bayescrash.study damping --quick    a first look in under a minute
      python -m bayescrash.study stiffness --seed 3 --out /tmp/stiff
      python -m bayescrash.study paper              the paper's numbers side by side
      python -m bayescrash.study damping_sweep      c1 (x c2) on a grid, calibrated car
      python -m bayescrash.study v10146             the real Camry test as the baseline
      python -m bayescrash.study v10146 --recording DIR   its EV5 folder elsewhere
      python -m bayescrash.study concealed [SET_DIR]  score the diagnosis on a concealed set
                                                    (default data/concealed)
      python -m bayescrash.study --study my.toml    any study file (see docs/studies.md)

    exit status: 0 success, 2 bad input or usage (bad study file, missing recording),
    1 any other failure. A run whose sampler did not converge still exits 0 but says
    NOT CONVERGED in its output, report and summary.json.
    """
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (its help is the command's manual)."""
    p = argparse.ArgumentParser(
        prog="python -m bayescrash.study",
        description="Run a design study (or the paper replication) and write a report.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "name",
        nargs="?",
        help="study name: a bundled study file (damping, stiffness, damping_sweep, "
        "stiffness_sweep, v10146, paper) or `concealed`",
    )
    p.add_argument(
        "set_dir",
        nargs="?",
        type=Path,
        metavar="SET_DIR",
        help=f"`concealed` only: the recordings to score ({concealed.DEFAULT_SET})",
    )
    p.add_argument("--study", type=Path, metavar="FILE", help="run this study file instead")
    p.add_argument(
        "--recording",
        type=Path,
        metavar="PATH",
        help="use this recording instead of the study file's [recording] path "
        "(same channel mapping), e.g. an EV5 folder elsewhere",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (reports/<study>/)")
    p.add_argument("--seed", type=int, default=0, help="random seed; same seed, same report (0)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="short sampler runs and fewer draws (marked QUICK in the report)",
    )
    add_resume_option(p)
    add_jobs_option(
        p,
        "share the walkers of each calibration (a design study, the paper) or "
        f"{concealed.JOBS_HELP} (`{concealed.NAME}`)",
    )
    concealed.add_options(p.add_argument_group("concealed study options"))
    return p


def _spec(args, parser):
    from bayescrash.study.spec import load_study, study_path

    if args.study and args.name:
        parser.error("give a study NAME or --study FILE, not both")
    if not args.study and not args.name:
        parser.error("which study? e.g. `python -m bayescrash.study damping` (see --help)")
    from dataclasses import replace

    spec = load_study(args.study if args.study else study_path(args.name))
    if args.recording is not None:
        spec = replace(spec, recording=args.recording.expanduser().resolve())
    # how many processes share the walkers is the machine's, not the study file's
    return replace(spec, sampler={**spec.sampler, "jobs": jobs(args)})


def execute(args, parser) -> int:
    """Run the chosen study; returns the exit status."""
    if args.name == concealed.NAME and not args.study:
        if args.resume:
            parser.error(f"--resume is not for `{concealed.NAME}` (it runs no long sampler)")
        return concealed.execute(args, parser)
    if args.set_dir is not None:
        parser.error(f"SET_DIR is only for `{concealed.NAME}`")
    spec = _spec(args, parser)
    out = args.out or spec.output_dir or Path("reports") / spec.name
    from bayescrash.cli.resume import discard_checkpoint, open_checkpoint

    inputs = [spec.source, getattr(spec, "recording", None)]
    folder = runner.output(out, args, inputs)
    checkpoint = open_checkpoint("study", out, args, inputs)
    if spec.kind == "paper":
        from bayescrash.report.paper import write_paper_report
        from bayescrash.study.paper import run_paper

        parts, result = run_paper(spec, seed=args.seed, quick=args.quick, checkpoint=checkpoint)
        paths = write_paper_report(spec, parts, result, folder.stage, args.seed, args.quick)
        converged = result.converged if result is not None else True
    else:
        from bayescrash.report.study import write_study_report
        from bayescrash.study.runner import run_study, say

        result = run_study(spec, seed=args.seed, quick=args.quick, checkpoint=checkpoint)
        say("writing the report")
        paths = write_study_report(result, folder.stage)
        converged = result.converged
        print(_headline(result))
    folder.commit()
    discard_checkpoint(out)
    paths = folder.finals(paths)
    if not converged:
        print("WARNING: a sampler did NOT CONVERGE; see the report's warnings.")
    print(f"report: {Path(paths['html']).resolve()}")
    print(f"summary: {Path(paths['summary']).resolve()}")
    return 0


def _headline(result) -> str:
    lines = [f"{result.spec.title}{' (QUICK RUN)' if result.quick else ''}"]
    if result.changes is not None:
        lines += _changes_headline(result)
    if not result.designs:
        return "\n".join(lines)
    comp = result.comparison()
    lines.append("  the seed paper's literal comparison (its priors as designs):")
    for d in result.designs:
        s = d.spreads()["posterior"][result.spec.headline]
        flag = "" if d.posterior.converged else "  NOT CONVERGED"
        lines.append(f"  {d.name:<18} {result.spec.headline} {s['mean']:8.1f} "
                     f"[{s['q05']:.1f}, {s['q95']:.1f}]{flag}")  # fmt: skip
    lines += [f"  {h['statement']}" for h in comp["headline"]]
    return "\n".join(lines)


def _changes_headline(result) -> list[str]:
    from bayescrash.report.changes import reading

    c, head = result.changes, result.spec.headline
    g = 9.80665
    s = c.baseline.metrics["chest_decel_peak_mps2"]
    q05, q95 = (float(x) for x in np.nanquantile(s, [0.05, 0.95]))
    flag = "" if c.posterior.converged else "  NOT CONVERGED"
    lines = [f"  baseline car (calibrated once): chest peak {np.nanmean(s):.0f} m/s^2 "
             f"({np.nanmean(s) / g:.1f} g), 90% [{q05:.0f}, {q95:.0f}]{flag}"]  # fmt: skip
    if result.spec.sweep is not None:
        return lines
    for v in c.variants:
        p = v.paired[head]
        lines.append(f"  {v.name:<18} d{head} {p['mean']:+8.1f} [{p['q05']:+.1f}, "
                     f"{p['q95']:+.1f}]  P(improvement) = {p['p_improvement']:.2f} "
                     f"({reading(p['p_improvement'], p['p_worse'])})")  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    """``bayescrash study ...``; exit status 0 success, 2 bad input or usage, 1 anything else."""
    return runner.run("bayescrash study", build_parser(), execute, argv)
