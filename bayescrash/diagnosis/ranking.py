"""Name the physics left out: screen, score and choose among candidate extensions.

See docs/diagnosis.md#screen-score-verdict for the screen, score, verdict and greedy
second step, and how the thresholds were fixed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from bayescrash.diagnosis.fitting import (
    SCORING_SETTINGS,
    CandidateFit,
    elpd_difference,
    evidence_breakdown,
    fit_map,
    sample_and_score,
)
from bayescrash.inference.sampler import SamplerSettings

#: Default decision rule (fixed on the development set; see docs/diagnosis.md).
DEFAULT_Z = 1.645
DEFAULT_MIN_DELTA = 4.0
#: Candidates scored by MCMC + LOO after screening.
DEFAULT_N_SCORED = 2


@dataclass(frozen=True)
class DecisionRule:
    """Accept a richer model when its ELPD gain exceeds ``max(min_delta, z * se)``."""

    z: float = DEFAULT_Z
    min_delta: float = DEFAULT_MIN_DELTA

    def accepts(self, delta: float, se: float) -> bool:
        """Whether an ELPD gain ``delta`` with standard error ``se`` clears the bar."""
        return delta > max(self.min_delta, self.z * se)

    def false_alarm_rate(self) -> float:
        """One-sided normal tail probability of one comparison at ``z``."""
        from scipy.stats import norm

        return float(norm.sf(self.z))


@dataclass
class Ranking:
    """Everything the selection produced."""

    baseline: CandidateFit
    screened: dict[str, CandidateFit]
    scored: dict[str, CandidateFit]
    verdict: str
    final: CandidateFit
    mechanisms: list[str]
    comparisons: list[dict] = field(default_factory=list)

    def candidate_table(self) -> list[dict]:
        """One row per first-step candidate: screening and (when scored) LOO figures."""
        rows = []
        for name, fit in self.screened.items():
            row = {
                "mechanism": name,
                "delta_loglik_map": fit.loglik_map - self.baseline.loglik_map,
                "n_extra_parameters": fit.n_dim - self.baseline.n_dim,
            }
            if name in self.scored:
                delta, se = elpd_difference(self.scored[name], self.baseline)
                row.update(
                    delta_elpd=delta,
                    delta_elpd_se=se,
                    pareto_k_max=float(self.scored[name].pareto_k.max()),
                    pareto_k_bad=int(np.sum(self.scored[name].pareto_k > 0.7)),
                )
            rows.append(row)
        return sorted(rows, key=lambda r: -r.get("delta_elpd", -np.inf))


def screening_score(fit: CandidateFit, base: CandidateFit) -> float:
    """BIC-penalised log-likelihood gain at the mode (larger is better)."""
    n_points = sum(ch.data.size for ch in base.likelihood.channels)
    extra = fit.n_dim - base.n_dim
    return 2.0 * (fit.loglik_map - base.loglik_map) - extra * np.log(max(n_points, 2))


def rank_mechanisms(
    make_fit: Callable[[Sequence[str]], CandidateFit],
    candidates: Sequence[str],
    rng: np.random.Generator,
    rule: DecisionRule = DecisionRule(),
    n_scored: int = DEFAULT_N_SCORED,
    greedy: bool = True,
    progress: Callable[[str], None] = lambda _: None,
    baseline_settings: SamplerSettings | None = None,
) -> Ranking:
    """Run the whole selection (see module docstring).

    Parameters
    ----------
    make_fit : callable
        ``make_fit(extensions, parent) -> CandidateFit`` at the mode (unscored),
        warm-started from the fitted ``parent`` (None for the baseline).
    candidates : sequence of str
        Extension names to try.
    rng : np.random.Generator
    rule : DecisionRule
    n_scored : int
        How many screened candidates get MCMC + LOO.
    greedy : bool
        Try a second mechanism on top of the first.
    progress : callable
        Receives one-line progress messages.
    baseline_settings : SamplerSettings, optional
        Sampler caps of the baseline's run (it is also the reported calibration).
    """
    progress("calibrating the paper's linear model")
    base = sample_and_score(make_fit((), None), rng, baseline_settings or SCORING_SETTINGS)
    screened = {}
    for name in candidates:
        progress(f"screening {name}")
        screened[name] = make_fit((name,), base)
    order = sorted(candidates, key=lambda n: -screening_score(screened[n], base))
    scored = {}
    for name in order[:n_scored]:
        progress(f"scoring {name} (MCMC + PSIS-LOO)")
        scored[name] = sample_and_score(screened[name], rng)
    best = max(scored, key=lambda n: elpd_difference(scored[n], base)[0])
    delta, se = elpd_difference(scored[best], base)
    comparisons = [
        {
            "step": 1,
            "candidate": best,
            "against": "linear",
            "delta_elpd": delta,
            "delta_elpd_se": se,
            "delta_elpd_by_evidence": evidence_breakdown(scored[best], base),
            "accepted": rule.accepts(delta, se),
        }
    ]
    if not rule.accepts(delta, se):
        return Ranking(base, screened, scored, "none", base, [], comparisons)
    final, mechanisms = scored[best], [best]
    if greedy:
        final, mechanisms = _greedy_step(
            make_fit, candidates, final, rng, rule, comparisons, progress
        )
    return Ranking(base, screened, scored, best, final, mechanisms, comparisons)


def _greedy_step(make_fit, candidates, winner, rng, rule, comparisons, progress):
    """Try each remaining extension on top of ``winner``; keep one if it clears the bar."""
    rest = [c for c in candidates if c not in winner.extensions]
    if not rest:
        return winner, list(winner.extensions)
    fits = {}
    for name in rest:
        progress(f"greedy step: screening {winner.label}+{name}")
        fits[name] = make_fit((*winner.extensions, name), winner)
    top = max(rest, key=lambda n: screening_score(fits[n], winner))
    progress(f"greedy step: scoring {winner.label}+{top}")
    second = sample_and_score(fits[top], rng)
    delta, se = elpd_difference(second, winner)
    accepted = rule.accepts(delta, se)
    comparisons.append(
        {
            "step": 2,
            "candidate": top,
            "against": winner.label,
            "delta_elpd": delta,
            "delta_elpd_se": se,
            "delta_elpd_by_evidence": evidence_breakdown(second, winner),
            "accepted": accepted,
        }
    )
    if accepted:
        return second, list(second.extensions)
    return winner, list(winner.extensions)


def make_fitter(vehicle, observations, config, static_crush_mm, rng, n_starts=3):
    """A ``make_fit(extensions, parent)`` closure for :func:`rank_mechanisms`.

    The baseline (no parent) gets the multi-start least-squares regression;
    candidates are warm-started from their parent's mode.
    """
    from bayescrash.diagnosis.fitting import fit_from_parent
    from bayescrash.inference.assembly import likelihood_and_space

    def make_fit(extensions, parent=None):
        lik, space = likelihood_and_space(
            vehicle, observations, extensions, config, static_crush_mm
        )
        if parent is None:
            return fit_map(lik, space, extensions, rng, n_starts)
        return fit_from_parent(lik, space, extensions, parent)

    return make_fit
