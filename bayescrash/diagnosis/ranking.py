"""Name the physics left out: weigh every candidate extension by its evidence and choose.

See docs/diagnosis.md#the-decision-rule for the Laplace Bayes factors, the verdict, the
second step (every pair of mechanisms), and how the bar was fixed on the development sets.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from bayescrash.diagnosis.fitting import (
    SCORING_SETTINGS,
    CandidateFit,
    elpd_difference,
    evidence_breakdown,
    fit_in_order,
    merge_fits,
    sample_and_score,
)
from bayescrash.inference.sampler import SamplerSettings
from bayescrash.model.physics import mechanism_of as registry_mechanism
from bayescrash.model.physics import reduced_form as registry_reduced_form

#: Default decision rule: the least Laplace log Bayes factor over the parent model that
#: names a mechanism (fixed on the development sets; see docs/diagnosis.md#the-decision-rule).
DEFAULT_MIN_LOG_BF = 2.0
#: How often a pair's second name was in the car, on the development sets: rows
#: ``(lowest log BF, highest, pairs named, second name in the car)`` of the best pair's
#: log Bayes factor over the best single (docs/diagnosis.md#how-far-a-second-name-goes;
#: truthsim seed 77 with both accelerometers and with the primary one, and
#: data/concealed-dev; benchmarks/decision_rule.py, 2026-12-24, read by
#: benchmarks/second_names.py into benchmarks/results/decision/second_names.json).
SECOND_NAME_RECORD: tuple[tuple[float, float, int, int], ...] = (
    (2.0, 16.0, 35, 5),
    (16.0, float("inf"), 6, 3),
)
#: Leading candidates sampled by MCMC and scored by PSIS-LOO (reported beside the evidence).
DEFAULT_N_SCORED = 1
#: Least gain of log posterior (nats) at which a parent's mode, refitted from a richer
#: candidate's mode, replaces the parent's own (see :func:`_settle_parent`).
PARENT_REFIT_MIN_GAIN = 0.5


@dataclass(frozen=True)
class DecisionRule:
    """Accept a richer model when its Laplace log Bayes factor exceeds ``min_log_bf``.

    The Bayes factor is the ratio of the two models' marginal likelihoods, each
    approximated at its posterior mode (:class:`~bayescrash.diagnosis.modes.LaplaceEvidence`);
    the prior odds are even.
    """

    min_log_bf: float = DEFAULT_MIN_LOG_BF

    def accepts(self, log_bf: float) -> bool:
        """Whether a log Bayes factor ``log_bf`` clears the bar."""
        return bool(log_bf > self.min_log_bf)

    def posterior_probability(self) -> float:
        """Posterior probability of the richer model at the bar, under even prior odds."""
        return float(1.0 / (1.0 + np.exp(-self.min_log_bf)))


def second_name_record(log_bf: float) -> tuple[float, float, int, int] | None:
    """The row of :data:`SECOND_NAME_RECORD` that holds a pair's log Bayes factor ``log_bf``."""
    for row in SECOND_NAME_RECORD:
        if row[0] < log_bf <= row[1]:
            return row
    return None


def log_bayes_factor(fit: CandidateFit, parent: CandidateFit) -> float:
    """Laplace log Bayes factor of ``fit`` over ``parent`` (larger favours ``fit``)."""
    return fit.log_evidence - parent.log_evidence


def loglik_breakdown(fit: CandidateFit, parent: CandidateFit) -> dict[str, float]:
    """Log-likelihood gain at the modes by evidence (channel acceleration, velocity, crush).

    The terms are the sequential conditionals that sum to each channel's joint
    log-likelihood, so a velocity entry is its gain given the channel's acceleration.
    """
    a = fit.likelihood.pointwise(fit.theta_map[None, :])
    b = parent.likelihood.pointwise(parent.theta_map[None, :])
    return {k: float(a[k].sum() - b[k].sum()) for k in a}


@dataclass
class Ranking:
    """Everything the selection produced.

    ``verdict``, ``mechanisms`` and ``screened``'s keys are extension names (the form of
    each mechanism, e.g. ``rate_hardening``); :class:`~bayescrash.diagnosis.run.Diagnosis`
    reports them as catalogue mechanisms (``Extension.mechanism``).
    """

    baseline: CandidateFit
    screened: dict[str, CandidateFit]
    verdict: str
    final: CandidateFit
    mechanisms: list[str]
    comparisons: list[dict] = field(default_factory=list)
    pairs: list[dict] = field(default_factory=list)

    def candidate_table(self) -> list[dict]:
        """One row per first-step candidate, best evidence first (LOO when it was sampled)."""
        rows = []
        for name, fit in self.screened.items():
            row = {
                "extension": name,
                "delta_log_evidence": log_bayes_factor(fit, self.baseline),
                "delta_loglik_map": fit.loglik_map - self.baseline.loglik_map,
                "n_extra_parameters": fit.n_dim - self.baseline.n_dim,
                "n_modes": len(fit.modes),
            }
            if fit.loo is not None:
                delta, se = elpd_difference(fit, self.baseline)
                row.update(
                    delta_elpd=delta,
                    delta_elpd_se=se,
                    pareto_k_max=float(fit.pareto_k.max()),
                    pareto_k_bad=int(np.sum(fit.pareto_k > 0.7)),
                )
            rows.append(row)
        return sorted(rows, key=lambda r: -r["delta_log_evidence"])


def _comparison(step: int, fit: CandidateFit, parent: CandidateFit, rule: DecisionRule) -> dict:
    """The record of one decision: evidence, its parts, and LOO when ``fit`` was scored."""
    log_bf = log_bayes_factor(fit, parent)
    out = {
        "step": step,
        "candidate": fit.extensions[-1],
        "model": fit.label,
        "against": parent.label,
        "delta_log_evidence": log_bf,
        "delta_loglik_map": fit.loglik_map - parent.loglik_map,
        "delta_occam": fit.evidence.occam - parent.evidence.occam,
        "delta_loglik_by_evidence": loglik_breakdown(fit, parent),
        "accepted": rule.accepts(log_bf),
    }
    if fit.loo is not None and parent.loo is not None:
        delta, se = elpd_difference(fit, parent)
        out.update(
            delta_elpd=delta,
            delta_elpd_se=se,
            delta_elpd_by_evidence=evidence_breakdown(fit, parent),
        )
    return out


def select_mechanisms(
    make_fit: Callable[[Sequence[str]], CandidateFit],
    candidates: Sequence[str],
    rule: DecisionRule = DecisionRule(),
    pairs: bool = True,
    progress: Callable[[str], None] = lambda _: None,
    mechanism_of: Callable[[str], str] = registry_mechanism,
    reduced_form: Callable[[str], str | None] = registry_reduced_form,
) -> Ranking:
    """The decision alone: modes and Laplace evidences, no MCMC.

    Parameters
    ----------
    make_fit : callable
        ``make_fit(extensions, parent) -> CandidateFit`` at the mode (unscored),
        warm-started from the fitted ``parent`` (None for the baseline).
    candidates : sequence of str
        Extension names to try.
    rule : DecisionRule
    pairs : bool
        Weigh every pair of mechanisms after the first step (:func:`_pair_step`).
    progress : callable
        Receives one-line progress messages.
    mechanism_of : callable
        The catalogue mechanism of a candidate (default: the extension registry's);
        no pair holds two forms of one mechanism.
    reduced_form : callable
        The candidate a form contains as a limit, or None (default: the registry's
        ``Extension.reduces_to``; :func:`_prefer_reduced`).

    Returns
    -------
    Ranking
        Unsampled: :func:`rank_mechanisms` samples and scores what the report needs.
    """
    progress("fitting the paper's linear model")
    base = make_fit((), None)
    progress(f"fitting {len(candidates)} candidates and weighing their evidence")
    fits = fit_all(
        make_fit,
        [((name,), base) for name in candidates],
        lambda i: progress(f"fitted {candidates[i]} ({i + 1}/{len(candidates)})"),
    )
    screened = dict(zip(candidates, fits, strict=True))
    base, screened = _settle_parent(make_fit, base, screened, rule, progress)
    order = sorted(candidates, key=lambda n: -log_bayes_factor(screened[n], base))
    comparisons = [_comparison(1, screened[order[0]], base, rule)]
    if not comparisons[0]["accepted"]:
        return Ranking(base, screened, "none", base, [], comparisons)
    final, mechanisms, pair_rows, pair_fits = screened[order[0]], [order[0]], [], {}
    best = final
    if pairs:
        final, mechanisms, pair_rows, pair_fits, best = _pair_step(
            make_fit, order, screened, rule, comparisons, progress, mechanism_of
        )
    final, mechanisms = _prefer_reduced(
        final, mechanisms, base, screened, pair_fits, best, rule, comparisons, reduced_form
    )
    return Ranking(base, screened, mechanisms[0], final, mechanisms, comparisons, pair_rows)


def _prefer_reduced(
    final, mechanisms, base, screened, pair_fits, best, rule, comparisons, reduced_form
):
    """Name the simpler candidate a named form contains, when it scores as well alone.

    A soft front of vanishing depth is a contact separation (below its depth it never
    carries force, so a front that springs back past it leaves the wall): its gain over
    the linear model may be the separation's, with a short onset on top. When the
    contained candidate alone clears the bar over the linear model ``base`` and comes
    within the bar of the form at the first step (the form is not decisively better),
    the contained one is named in its place: with the model's other member when that
    pair, already fitted at the second step, clears the bar over the best single
    ``best``; else alone if the form was the verdict (a form named second stays when
    its twin pair does not clear the bar). The change is recorded in
    ``comparisons`` (``replaces``). On the truthsim development set (seed 77) three
    soft fronts gave way so, each on a car with a contact separation and no stiffening
    front (docs/diagnosis.md#the-decision-rule).

    Returns
    -------
    final : CandidateFit
    mechanisms : list of str
    """
    for form in mechanisms:
        simpler = reduced_form(form)
        if simpler is None or simpler in mechanisms or simpler not in screened:
            continue
        if not rule.accepts(log_bayes_factor(screened[simpler], base)):
            continue  # the contained candidate explains nothing on its own
        if rule.accepts(log_bayes_factor(screened[form], screened[simpler])):
            continue  # the form is decisively better than the candidate it contains
        others = [e for e in mechanisms if e != form]
        twin = next((k for k in pair_fits if others and set(k) == {simpler, *others}), None)
        if twin is not None and rule.accepts(log_bayes_factor(pair_fits[twin], best)):
            new_final, new_mechanisms = pair_fits[twin], list(twin)
        elif form == mechanisms[0]:
            new_final, new_mechanisms = screened[simpler], [simpler]
        else:
            continue
        record = _comparison(len(comparisons) + 1, new_final, best, rule)
        record.update(candidate=simpler, replaces=form, replaced_model=final.label,
                      accepted=True)  # fmt: skip
        comparisons.append(record)
        return new_final, new_mechanisms
    return final, mechanisms


def rank_mechanisms(
    make_fit: Callable[[Sequence[str]], CandidateFit],
    candidates: Sequence[str],
    rng: np.random.Generator,
    rule: DecisionRule = DecisionRule(),
    n_scored: int = DEFAULT_N_SCORED,
    pairs: bool = True,
    progress: Callable[[str], None] = lambda _: None,
    baseline_settings: SamplerSettings | None = None,
    reference_settings: SamplerSettings = SCORING_SETTINGS,
    mechanism_of: Callable[[str], str] = registry_mechanism,
    reduced_form: Callable[[str], str | None] = registry_reduced_form,
) -> Ranking:
    """Run the whole selection (:func:`select_mechanisms`), then sample for the report.

    Parameters
    ----------
    make_fit, candidates, rule, pairs, progress, mechanism_of, reduced_form
        As :func:`select_mechanisms`.
    rng : np.random.Generator
    n_scored : int
        When no candidate clears the bar, how many of the leading ones are still sampled
        by MCMC and scored by PSIS-LOO for the report (not for the decision). An
        accepted model is sampled by the caller (the diagnosis' final run).
    baseline_settings : SamplerSettings, optional
        Sampler caps of the baseline's run when the verdict is ``none`` (it is then
        the reported model; default :data:`SCORING_SETTINGS`).
    reference_settings : SamplerSettings
        Sampler caps of the baseline's run when a mechanism is named (it is then only
        the "before" reference of the checks, ratings and ELPD difference), and of the
        leading candidates' runs scored for the report when none is.

    Notes
    -----
    The decision needs only the modes and their Laplace evidence, so the baseline is
    sampled after it, with the caps its role needs.
    """
    ranking = select_mechanisms(
        make_fit, candidates, rule, pairs, progress, mechanism_of, reduced_form
    )
    accepted = ranking.verdict != "none"
    progress("sampling the paper's linear model (MCMC + PSIS-LOO)")
    base_caps = reference_settings if accepted else (baseline_settings or SCORING_SETTINGS)
    sample_and_score(ranking.baseline, rng, base_caps)
    if not accepted:  # sampled for the report (an accepted model is sampled by the caller)
        screened, base = ranking.screened, ranking.baseline
        order = sorted(screened, key=lambda n: -log_bayes_factor(screened[n], base))
        for name in order[:n_scored]:
            progress(f"scoring {name} out of sample (MCMC + PSIS-LOO)")
            sample_and_score(screened[name], rng, reference_settings)
        ranking.comparisons[0] = _comparison(1, screened[order[0]], base, rule)
    return ranking


def _pair_step(make_fit, order, screened, rule, comparisons, progress, mechanism_of):
    """Weigh every pair of mechanisms; keep the best if it clears the bar over the best single.

    Forward selection (adding to the first step's winner only) misses a pair whose
    members explain little alone and much together: on the truthsim development set
    a plastic unloading read alone as a time offset or a stiffening front was, with a
    bottoming out, the best model of all (docs/diagnosis.md#the-decision-rule). So
    every pair of candidates of two different mechanisms (``mechanism_of``) is fitted,
    warm-started from its stronger member's mode (the first in ``order``), and the pair
    of highest evidence is weighed against the best single, ``screened[order[0]]``.
    The pairs that contain that single refit it from their modes first when their mode
    is better (:func:`_settle_parent`), as the first step does for the linear model.

    Returns
    -------
    final : CandidateFit
        The accepted pair, else the best single.
    mechanisms : list of str
        Its extensions, the stronger single first (that is the verdict).
    rows : list of dict
        Every pair fitted, best evidence first (:func:`pair_rows`).
    fits : dict of (str, str) to CandidateFit
        Every pair's fit, keyed by its extensions (the stronger single first).
    best : CandidateFit
        The best single the pairs were weighed against (refitted when a pair's mode
        showed it stuck).
    """
    winner = screened[order[0]]
    # combinations of ``order`` keep its order: the stronger single comes first
    pairs = [
        (a, b) for a, b in itertools.combinations(order, 2) if mechanism_of(a) != mechanism_of(b)
    ]
    if not pairs:
        return winner, list(winner.extensions), [], {}, winner
    progress(f"second step: fitting {len(pairs)} pairs of mechanisms")
    done = fit_all(
        make_fit,
        [(p, screened[p[0]]) for p in pairs],
        lambda i: progress(f"second step: fitted {'+'.join(pairs[i])} ({i + 1}/{len(pairs)})"),
    )
    fits = dict(zip(pairs, done, strict=True))
    with_winner = {k[1]: f for k, f in fits.items() if k[0] == order[0]}
    winner, with_winner = _settle_parent(make_fit, winner, with_winner, rule, progress)
    fits.update({(order[0], second): f for second, f in with_winner.items()})
    top = max(fits, key=lambda k: fits[k].log_evidence)
    comparisons.append(_comparison(2, fits[top], winner, rule))
    rows = pair_rows(fits, winner, mechanism_of)
    if comparisons[-1]["accepted"]:
        return fits[top], list(top), rows, fits, winner
    return winner, list(winner.extensions), rows, fits, winner


def pair_rows(
    fits: dict[tuple[str, str], CandidateFit],
    single: CandidateFit,
    mechanism_of: Callable[[str], str] = registry_mechanism,
) -> list[dict]:
    """One row per pair fitted at the second step, best evidence first.

    The alternatives an engineer weighs beside the verdict: each pair's Laplace log
    Bayes factor over the best single (the second step's bar applies to the first
    row only) and its log-likelihood gain at the mode.

    Parameters
    ----------
    fits : dict of (str, str) to CandidateFit
        The pairs' fits, keyed by their extensions (the stronger single first).
    single : CandidateFit
        The best single, the pairs' reference.
    mechanism_of : callable
        The catalogue mechanism of an extension.

    Returns
    -------
    list of dict
        ``extensions``, ``mechanisms`` (both length 2), ``delta_log_evidence`` and
        ``delta_loglik_map`` over ``single``.
    """
    rows = [
        {
            "extensions": list(key),
            "mechanisms": [mechanism_of(e) for e in key],
            "delta_log_evidence": log_bayes_factor(fit, single),
            "delta_loglik_map": fit.loglik_map - single.loglik_map,
        }
        for key, fit in fits.items()
    ]
    return sorted(rows, key=lambda r: -r["delta_log_evidence"])


def _settle_parent(make_fit, parent, fits, rule, progress, max_refits=2):
    """Guard the Bayes factors against a parent stuck at a poorer mode than its children saw.

    A child is its parent plus one extension, warm-started from the parent's mode; its
    mode search can leave the parent's basin. When the leading child clears the bar, the
    parent is refitted from the child's mode (the shared parameters; the extension at
    rest): if that raises the parent's log posterior by more than
    :data:`PARENT_REFIT_MIN_GAIN`, the parent's own mode was a local one: the new mode
    joins the parent's modes (:func:`~bayescrash.diagnosis.fitting.merge_fits`; the old
    stays if a valley separates them, weighed by its mass) and every child is refitted
    from the parent's modes, keeping those of both its fits. At most ``max_refits``
    rounds.

    Returns
    -------
    parent : CandidateFit
    fits : dict of str to CandidateFit
        The children by their added extension.
    """
    for _ in range(max_refits):
        top = max(fits, key=lambda n: log_bayes_factor(fits[n], parent))
        if not rule.accepts(log_bayes_factor(fits[top], parent)):
            break
        refit = make_fit(parent.extensions, fits[top])
        if refit.log_post_map <= parent.log_post_map + PARENT_REFIT_MIN_GAIN:
            break
        progress(
            f"{parent.label}: a better mode found from {fits[top].label}'s "
            f"({refit.log_post_map - parent.log_post_map:+.1f} log posterior); refitting"
        )
        parent.notes.append(
            f"mode refitted from {fits[top].label}'s: log posterior "
            f"{parent.log_post_map:.1f} -> {refit.log_post_map:.1f}"
        )
        refit.notes.extend(parent.notes)
        parent = merge_fits(refit, parent)
        olds = list(fits.items())
        news = fit_all(make_fit, [(old.extensions, parent) for _, old in olds])
        for (name, old), new in zip(olds, news, strict=True):
            fits[name] = merge_fits(new, old)
    return parent, fits


def fit_all(
    make_fit: Callable[..., CandidateFit],
    requests: Sequence[tuple[Sequence[str], CandidateFit]],
    done: Callable[[int], None] = lambda _: None,
) -> list[CandidateFit]:
    """Fit every ``(extensions, parent)`` of ``requests``, in order.

    A :class:`~bayescrash.diagnosis.fitting.ModeFitter` fits them at once
    (:meth:`~bayescrash.diagnosis.fitting.ModeFitter.many`, in parallel when it has
    ``jobs``); any other ``make_fit`` callable one by one. ``done(i)`` is called as
    request ``i`` is fitted, in order.
    """
    many = getattr(make_fit, "many", None)
    if many is not None:
        return many(requests, done)
    return fit_in_order(make_fit, requests, done)
