"""The whole diagnosis of one recording: fit, locate, name, model, predict.

:func:`diagnose_recording` returns a :class:`Diagnosis` whose :meth:`to_json` is the
``diagnosis.json``. See docs/conventions.md#diagnosisjson-the-keys-other-tools-read-add-more-freely.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from bayescrash.diagnosis import checks
from bayescrash.diagnosis.fitting import (
    SCORING_SETTINGS,
    CandidateFit,
    ModeFitter,
    elpd_difference,
    sample_and_score,
)
from bayescrash.diagnosis.ranking import (
    SECOND_NAME_RECORD,
    DecisionRule,
    Ranking,
    log_bayes_factor,
    loglik_breakdown,
    rank_mechanisms,
    second_name_record,
)
from bayescrash.diagnosis.scan import PHASE_NAMES, MismatchWindow, locate_mismatch
from bayescrash.inference.assembly import load_for_channels
from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig
from bayescrash.inference.noise import GPDiscrepancy
from bayescrash.inference.observations import observations_from_recording, parse_channel_spec
from bayescrash.inference.rating import ChannelCurves, channel_curves, ratings_json
from bayescrash.inference.sampler import SamplerSettings, single_threaded_blas
from bayescrash.inference.summary import SCHEMA_STATS, describe
from bayescrash.model.physics import (
    ParameterSpec,
    candidate_names,
    get_extension,
    mechanism_label,
    mechanism_of,
)
from bayescrash.model.vehicle import Vehicle
from bayescrash.propagation.model_form import SCALES, allowance, channel_configuration
from bayescrash.propagation.occupant import RestraintPriors
from bayescrash.propagation.propagate import kept_crush
from bayescrash.propagation.sensor import (
    SensorKinematics,
    sensor_kinematics,
    sensor_metrics,
    sensor_occupant_loads,
)
from bayescrash.recordings import Recording
from bayescrash.recordings.plausibility import setup_record
from bayescrash.signal import cfc_filter
from bayescrash.signal.grid import TimeGrid
from bayescrash.signal.noise import DEPARTURE_WINDOW_S, departure_time
from bayescrash.units import G0

#: Window labels consistent with a mechanism's declared phase: the phase itself and
#: its neighbours (the linear model's own phase boundaries are uncertain).
COMPATIBLE_PHASES: dict[str, set[str]] = {
    "onset": {"pre_contact", "onset", "loading"},
    "loading": {"onset", "loading", "peak"},
    "peak": {"loading", "peak", "unloading"},
    "unloading": {"peak", "unloading", "rebound"},
    "rebound": {"unloading", "rebound", "after_separation"},
    "whole_pulse": set(PHASE_NAMES),
}

#: Family-wise false-alarm rate of the mismatch localisation.
LOCALISATION_FALSE_ALARM = 0.01

#: Sampler caps of the reported model: the final one, or the baseline when the verdict is
#: ``none`` (longer than scoring runs; a baseline beside a named mechanism gets those).
POSTERIOR_SETTINGS = SamplerSettings(min_steps=800, chunk=400, max_steps=2400, max_wall_s=600.0)


@dataclass
class Diagnosis:
    """Result of :func:`diagnose_recording`."""

    recording: Recording
    ranking: Ranking
    windows: list[MismatchWindow]
    threshold: float
    checks: dict
    predicted: dict
    window_rms: list[dict]
    wall_s: float
    rule: DecisionRule
    extras: dict = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        """The catalogue mechanism named, or ``"none"``."""
        v = self.ranking.verdict
        return v if v == "none" else mechanism_of(v)

    @property
    def mechanisms(self) -> list[str]:
        """Catalogue mechanisms of the final model, in the order they were added."""
        return [mechanism_of(e) for e in self.ranking.mechanisms]

    @property
    def extensions(self) -> list[str]:
        """The final model's extensions (the form of each mechanism), in order."""
        return list(self.ranking.mechanisms)

    def curves(self) -> dict[str, dict[str, ChannelCurves]]:
        """Full-rate curves per channel of ``"baseline"`` and ``"extended"`` (cached).

        ``"extended"`` is the final model; it is the baseline's own curves when the
        verdict is ``none``. These are the curves the ISO/TS 18571 ratings compare.
        """
        cache = self.__dict__.setdefault("_curves", {})
        if not cache:
            base, final = self.ranking.baseline, self.ranking.final
            cache["baseline"] = fit_curves(base)
            cache["extended"] = cache["baseline"] if final is base else fit_curves(final)
        return cache

    def to_json(self) -> dict:
        """The ``diagnosis.json`` content."""
        base, final = self.ranking.baseline, self.ranking.final
        base_sampling = base.sampling()
        sampling = (base_sampling if final is base else final.sampling()) or {}
        out = {
            "verdict": self.verdict,
            "mechanisms": self.mechanisms,
            "extensions": self.extensions,
            "mismatch_windows": [w.as_dict() for w in self.windows],
            "baseline": {
                "rmse_mps2": checks.rmse(base),
                "elpd_loo": base.elpd,
                "elpd_loo_se": base.elpd_se,
                "parameters": _param_stats(base),
                "rating": ratings_json(self.curves()["baseline"]),
                "sampling": base_sampling,
                "modes": base.modes_json(),
                "notes": list(base.notes),
            },
            "extended": {
                "model": final.label,
                "rmse_mps2": checks.rmse(final),
                "elpd_loo": final.elpd,
                "elpd_loo_se": final.elpd_se,
                "parameters": _param_stats(final, extension_only=True),
                "all_parameters": _param_stats(final),
                "rating": ratings_json(self.curves()["extended"]),
                "same_as_baseline": final is base,
                "sampling": sampling or None,
                "modes": final.modes_json(),
                "notes": list(final.notes),
            },
            # the reported (final) model's sampler, by the package's convergence rule
            "converged": bool(sampling.get("converged", False)),
            "rhat_max": sampling.get("rhat_max"),
            "ess_bulk_min": sampling.get("ess_bulk_min"),
            "candidates": _candidates(self.ranking),
            "selection_steps": self.ranking.comparisons,
            "pairs": self.ranking.pairs,
            "predicted": self.predicted,
            "evidence": base.likelihood.evidence_kinds(),
            "front_decel_bound": base.likelihood.front_bound(),
            "checks": self.checks,
            "windows_residual_rms": self.window_rms,
            "decision_rule": {
                "criterion": "laplace_log_bayes_factor",
                "min_log_bf": self.rule.min_log_bf,
                "posterior_probability_at_bar": self.rule.posterior_probability(),
                "second_name_record": [
                    {"log_bf_above": lo, "log_bf_to": hi, "pairs_named": n, "second_in_car": k}
                    for lo, hi, n, k in SECOND_NAME_RECORD
                ],
            },
            "localisation": {"false_alarm": LOCALISATION_FALSE_ALARM, "threshold": self.threshold},
            "explanation": explain(self),
            "recording": {
                "source": self.recording.metadata.source,
                "title": self.recording.metadata.title,
                "setup": setup_record(self.recording.metadata),
            },
            "wall_s": self.wall_s,
        }
        out.update(self.extras)
        return out


def fit_curves(fit: CandidateFit, n_draws: int = 200) -> dict[str, ChannelCurves]:
    """Full-rate curves of a fitted candidate (its posterior draws, else its mode)."""
    draws = fit.theta_draws if fit.theta_draws is not None else fit.theta_map[None, :]
    return channel_curves(fit.likelihood, draws, n_draws)


def _param_stats(fit: CandidateFit, extension_only: bool = False) -> dict:
    names = fit.space.names[: fit.likelihood.n_model]
    start = 4 if extension_only else 0
    draws = fit.theta_draws if fit.theta_draws is not None else fit.theta_map[None, :]
    return {names[j]: describe(draws[:, j], SCHEMA_STATS) for j in range(start, len(names))}


def _candidates(ranking: Ranking) -> list[dict]:
    rows = []
    for row in ranking.candidate_table():
        entry = {
            "mechanism": mechanism_of(row["extension"]),
            "extension": row["extension"],
            "delta_log_evidence": row["delta_log_evidence"],
            "delta_loglik_map": row["delta_loglik_map"],
            "n_modes": row["n_modes"],
        }
        for key in ("delta_elpd", "delta_elpd_se", "pareto_k_max", "pareto_k_bad"):
            if key in row:
                entry[key] = row[key]
        entry["phase"] = get_extension(row["extension"]).phase
        rows.append(entry)
    return rows


#: Channel frequency class of the predicted barrier force (load-cell walls are reported
#: at CFC60) and how long before contact its zero history starts, so the filter sees
#: the force rise from zero instead of a reflected copy of its value at contact.
BARRIER_CFC = 60
BARRIER_LEAD_S = 0.02


def barrier_force(lik: CrashLikelihood, theta: np.ndarray, end_s: float = 0.3) -> dict:
    """The model's barrier force on the recording's clock, raw and after CFC60.

    Parameters
    ----------
    lik : CrashLikelihood
    theta : ndarray, shape (n_draws, n_model)
        Model parameters (the recording's extensions kept: a time offset moves contact).
    end_s : float
        End of the history (s).

    Returns
    -------
    dict
        ``times`` (n,), ``raw`` and ``filtered`` (n_draws, n) in N, from
        ``-BARRIER_LEAD_S``; ``contact_s`` (n_draws,); ``response``, the simulator's
        :class:`~bayescrash.model.solvers.response.Response` (``a1``, ``v1``, ``v2``,
        ``x1``, ``x2`` and the scalars).
    """
    grid = TimeGrid(-BARRIER_LEAD_S, lik.dt, round((end_s + BARRIER_LEAD_S) / lik.dt) + 1)
    resp = lik.model.simulate(theta, grid, ("barrier_force", "a1", "v1", "v2", "x1", "x2"))
    raw = np.asarray(resp["barrier_force"], dtype=float)
    return {
        "times": grid.times,
        "raw": raw,
        "filtered": cfc_filter(raw, grid.dt_s, BARRIER_CFC),
        "contact_s": lik.model.contact_times(theta),
        "response": resp,
    }


def predicted_quantities(fit: CandidateFit, rng: np.random.Generator, n_draws: int = 200) -> dict:
    """Quantities the recording did not contain, from the model's posterior draws.

    The barrier force is the model's front-element force after CFC60 (as load cells
    are reported): its peak, the time of the peak, the impulse and the force at
    contact (the Kelvin damper's ``c1 v0`` step; docs/diagnosis.md#predicted-quantities).
    The permanent crush is the front's crush when the car leaves the barrier plus the
    set the link keeps (:func:`~bayescrash.propagation.propagate.kept_crush`: a
    bottoming out's closure beyond its gap: ``link_set_m``); ``law_set_m``, the
    set the model's own front law keeps (zero for an elastic front), is what the
    static-crush evidence is compared with. ``at_sensor`` adds, per fitted channel of a
    mass, the pulse metrics at that sensor with the discrepancy the recording showed
    (:func:`sensor_predictions`); ``model_form`` the barrier force's and the permanent
    crush's intervals widened by the model-form allowance fitted on a development set
    (:mod:`bayescrash.propagation.model_form`; the crush's by whether a bottoming out
    is named; the at-sensor metrics carry theirs in their own block).
    """
    lik = fit.likelihood
    draws = fit.theta_draws if fit.theta_draws is not None else fit.theta_map[None, :]
    full = draws[:: max(1, draws.shape[0] // n_draws)]
    sub = full[:, : lik.n_model]
    bf = barrier_force(lik, sub)
    resp, times, force = bf["response"], bf["times"], bf["filtered"]
    v = lik.model.vehicle
    v_cg = (v.m1_kg * resp["v1"] + v.m2_kg * resp["v2"]) / v.test_mass_kg

    def stats(x):
        return describe(x, SCHEMA_STATS)

    peak = force.max(axis=1)
    peak_t = times[force.argmax(axis=1)]
    impulse = np.trapezoid(np.maximum(bf["raw"], 0.0), dx=lik.dt, axis=1)
    rows = np.arange(sub.shape[0])
    first = np.minimum(np.searchsorted(times, bf["contact_s"], side="right"), times.size - 1)
    at_contact = bf["raw"][rows, first]
    crush = kept_crush(lik.model, sub, resp["x1"], resp["x2"], bf["raw"])
    link_set = lik.model.link_set(sub, np.max(resp["x2"] - resp["x1"], axis=1))
    rebound = v_cg.min(axis=1)
    front_decel = np.max(-cfc_filter(resp["a1"], lik.dt, BARRIER_CFC), axis=1)
    spreads = {
        "permanent_crush_m": stats(crush),
        "law_set_m": stats(resp["permanent_crush_m"]),
        "link_set_m": stats(link_set),
        "barrier_force_peak_N": stats(peak),
        "barrier_force_peak_time_s": stats(peak_t),
        "barrier_impulse_Ns": stats(impulse),
        "barrier_force_at_contact_N": stats(at_contact),
        "rebound_velocity_mps": stats(rebound),
        "front_mass_peak_decel_mps2": stats(front_decel),
    }
    config = channel_configuration(lik)
    mechanisms = [mechanism_of(e) for e in fit.extensions]
    model_form = {}
    for name in (q for q in SCALES if q in spreads):
        s = spreads[name]
        widened = allowance(name, config, s["q05"], s["q95"], mechanisms)
        if widened is not None:
            model_form[name] = widened
    return {
        "permanent_crush_m": float(np.mean(crush)),
        "barrier_force_peak_N": float(np.mean(peak)),
        "barrier_force_peak_time_s": float(np.mean(peak_t)),
        "barrier_impulse_Ns": float(np.mean(impulse)),
        "barrier_force_cfc": BARRIER_CFC,
        "rebound_velocity_mps": float(np.mean(rebound)),
        "front_mass_peak_decel_mps2": float(np.median(front_decel)),
        "spreads": spreads,
        "model_form": model_form,
        "model": fit.label,
        "at_sensor": sensor_predictions(lik, full, rng),
    }


def sensor_predictions(
    lik: CrashLikelihood, theta: np.ndarray, rng: np.random.Generator
) -> dict[str, dict]:
    """Pulse metrics at each recorded sensor of a mass, discrepancy included.

    The Kennedy-O'Hagan prediction of the tested car where the channel was recorded
    (:mod:`bayescrash.propagation.sensor`), keyed by observation name; empty unless
    the noise model has a discrepancy (``gp``). A compartment (``m2``) channel's block
    adds ``model_form``: its metrics' intervals widened by the model-form allowance
    (:mod:`bayescrash.propagation.model_form`), where one was fitted.
    """
    out = {}
    config = channel_configuration(lik)
    for ch in lik.channels:
        if ch.obs.mass not in ("m1", "m2") or not isinstance(ch.noise, GPDiscrepancy):
            continue
        kin = sensor_kinematics(lik, theta, rng, ch.obs.channel_id, end_s=SENSOR_END_S)
        met = {k: describe(v, SCHEMA_STATS) for k, v in sensor_metrics(kin).items()}
        block = {"mass": ch.obs.mass, **met}
        if ch.obs.mass == "m2":  # the compartment: occupant loads, model-form allowance
            block["occupant"] = occupant_predictions(kin, rng.spawn(1)[0])
            widened = {k: allowance(f"at_sensor.{k}", config, s["q05"], s["q95"])
                       for k, s in met.items()}  # fmt: skip
            widened = {k: w for k, w in widened.items() if w is not None}
            if widened:
                block["model_form"] = widened
        out[ch.obs.name] = block
    return out


def occupant_predictions(
    kin: SensorKinematics, rng: np.random.Generator, priors: RestraintPriors | None = None
) -> dict:
    """Chest loads of an occupant on the predicted compartment pulse, with their spreads.

    One restraint draw from ``priors`` (default :class:`RestraintPriors`) per posterior
    draw of the pulse (:func:`bayescrash.propagation.sensor.sensor_occupant_loads`);
    ``restraint`` says which priors (docs/occupant.md).
    """
    priors = priors or RestraintPriors()
    restraint = priors.sample(rng, kin.accel.shape[0])
    loads = sensor_occupant_loads(kin, restraint, priors.mass_kg)
    out: dict = {k: describe(v) for k, v in loads.items()}
    out["restraint"] = priors.describe()
    return out


#: End (s) of the record predicted at the sensors (the discrepancy relaxes to its prior
#: after the fit window).
SENSOR_END_S = 0.3


def diagnose_recording(
    recording: Recording | str | Path,
    channels: Sequence[str] | None = None,
    seed: int = 0,
    rule: DecisionRule | None = None,
    candidates: Sequence[str] | None = None,
    window: Sequence[float] | None = None,
    config: LikelihoodConfig | None = None,
    progress: Callable[[str], None] = lambda _: None,
    pairs: bool = True,
    posterior: SamplerSettings = POSTERIOR_SETTINGS,
    jobs: int = 1,
    contact_bound: bool = False,
) -> Diagnosis:
    """Diagnose one recording (see the package docs, docs/diagnosis.md).

    Parameters
    ----------
    recording : Recording, str or Path
    channels : sequence of str, optional
        Channel choices (``"95:m1"``); default: the compartment's primary X accelerometer
        (:meth:`Recording.default_channel_id`).
    seed : int
        Seed of the ``np.random.Generator`` used for every random step.
    rule : DecisionRule, optional
    candidates : sequence of str, optional
        Extensions to try (default: every registered extension that declares itself a
        candidate, :func:`bayescrash.model.physics.candidate_names`, so one registered
        from outside the package is tried too).
    window : (float, float), optional
        Fit window (s); default :func:`diagnosis_window`: from 20 ms before
        contact (so a time offset shows) to 10 ms before the end of the record (so
        what happens after separation counts).
    config : LikelihoodConfig, optional
    progress : callable
        Receives one-line progress messages.
    pairs : bool
        After the first step, weigh every pair of mechanisms against the best single
        (docs/diagnosis.md#the-decision-rule).
    posterior : SamplerSettings
        Caps of the reported model's run (the final model, or the baseline when the
        verdict is ``none``): default :data:`POSTERIOR_SETTINGS`; the concealed study's
        ``--short-final`` passes the scoring caps
        (:data:`~bayescrash.diagnosis.fitting.SCORING_SETTINGS`), ``diagnose
        --final-steps`` a longer cap.
    jobs : int
        Processes that fit the candidates and the pairs at their modes and share the
        walkers of every MCMC run (the same verdict and figures for any number;
        ``diagnose`` uses every core, the fleet runner and the concealed study one per
        recording).
    contact_bound : bool
        Bound first contact by the recording's departure from its pre-contact noise
        plus 1 ms (:func:`recording_fitter`). Physically required, but off by default:
        without the gradual onset of a real front in the model, the time offset is its
        stand-in, and on truthsim's calibration set the bound raised the barrier force
        peak's median error from 9% to 24% (docs/diagnosis.md#fitting-a-candidate).
    """
    with single_threaded_blas():  # small matrices: threads only contend
        start = time.perf_counter()
        rule = rule or DecisionRule()
        candidates = candidate_names() if candidates is None else tuple(candidates)
        rng = np.random.default_rng(seed)
        rec, make_fit, crush = recording_fitter(
            recording, channels, window, config, rng, jobs, contact_bound
        )
        posterior = replace(posterior, jobs=jobs)
        ranking = rank_mechanisms(
            make_fit,
            candidates,
            rng,
            rule,
            pairs=pairs,
            progress=progress,
            baseline_settings=posterior,
            reference_settings=replace(SCORING_SETTINGS, jobs=jobs),
        )
        if ranking.final is not ranking.baseline:
            progress(f"sampling the posterior of {ranking.final.label} (MCMC + PSIS-LOO)")
            ranking.final = sample_and_score(ranking.final, rng, posterior)
        progress("locating the mismatch")
        phases = checks.model_phases(ranking.baseline)
        ch = ranking.baseline.likelihood.channels[0]
        z = checks.whitened_residuals(ranking.baseline, noise_from=ranking.final)
        windows, threshold = locate_mismatch(ch.times, z, phases, LOCALISATION_FALSE_ALARM)
        fits = {"linear": ranking.baseline}
        if ranking.final is not ranking.baseline:
            fits[ranking.final.label] = ranking.final
        delta, se = elpd_difference(ranking.final, ranking.baseline)
        return Diagnosis(
            rec,
            ranking,
            windows,
            threshold,
            checks.derived_checks(fits, crush, rng),
            predicted_quantities(ranking.final, rng),
            checks.window_residuals(fits, windows),
            time.perf_counter() - start,
            rule,
            {
                "phases_s": phases.as_dict(),
                "departure_s": channel_departures(ranking.baseline.likelihood),
                "final_vs_baseline": {
                    "delta_elpd": delta,
                    "se": se,
                    "delta_log_evidence": log_bayes_factor(ranking.final, ranking.baseline),
                },
            },
        )


def channel_departures(lik: CrashLikelihood) -> dict[str, float | None]:
    """By when each fitted channel has left its pre-contact noise (s), by channel id.

    :func:`bayescrash.signal.noise.departure_time` of the raw samples; None where the
    recording has too little before contact to tell.
    """
    return {
        ch.obs.channel_id: departure_time(ch.obs.values, ch.obs.grid.t0_s, ch.obs.grid.dt_s)
        for ch in lik.channels
    }


def earliest_departure(extras: dict) -> float | None:
    """The earliest of ``extras["departure_s"]`` (None when no channel tells)."""
    times = [t for t in (extras.get("departure_s") or {}).values() if t is not None]
    return min(times) if times else None


#: How far past the earliest departure from pre-contact noise first contact may lie (s):
#: one window of the departure detector. A model that pushes its force at contact
#: (the linear model's damper step) departs within that window, and the model without
#: a time offset (contact at zero) must stay inside the bound, away from its edge.
CONTACT_SLACK_S = DEPARTURE_WINDOW_S

#: Latest end of the default diagnosis window (s): a frontal pulse and its rebound
#: are over by then, and the discrepancy covariance grows with the window.
DIAGNOSIS_WINDOW_END_S = 0.2


def recording_fitter(
    recording: Recording | str | Path,
    channels: Sequence[str] | None,
    window: Sequence[float] | None,
    config: LikelihoodConfig | None,
    rng: np.random.Generator,
    jobs: int = 1,
    contact_bound: bool = False,
) -> tuple[Recording, ModeFitter, np.ndarray | None]:
    """The recording, the diagnosis' ``make_fit`` on it, and its static crush (mm) if any.

    Every model is scored on the measured static crush too (an elastic one predicts
    none). With ``contact_bound``, first contact is bounded by the earliest time a
    fitted channel has left its pre-contact noise
    (:func:`bayescrash.signal.noise.departure_time`) plus :data:`CONTACT_SLACK_S`
    (docs/diagnosis.md#fitting-a-candidate: off by default). ``rng``
    drives the baseline's multi-start least squares; ``jobs`` processes
    fit the candidates and pairs (:class:`~bayescrash.diagnosis.fitting.ModeFitter`).
    """
    rec = load_for_channels(recording, channels)
    obs = observations_from_recording(rec, channels, window or diagnosis_window(rec, channels))
    vehicle = Vehicle.from_metadata(rec.metadata)
    crush = rec.metadata.static_crush_mm if np.size(rec.metadata.static_crush_mm) else None
    departures = (
        [departure_time(o.values, o.grid.t0_s, o.grid.dt_s) for o in obs] if contact_bound else []
    )
    departures = [t for t in departures if t is not None]
    make_fit = ModeFitter(
        vehicle,
        obs,
        config or LikelihoodConfig(),
        crush,
        rng,
        jobs=jobs,
        latest_contact_s=min(departures) + CONTACT_SLACK_S if departures else None,
    )
    return rec, make_fit, crush


def diagnosis_window(rec: Recording, channels: Sequence[str] | None) -> tuple[float, float]:
    """Default fit window: [-20 ms (or the record start), min(200 ms, record end - 10 ms)]."""
    keys = [parse_channel_spec(c)[0] for c in channels] if channels else [rec.default_channel_id()]
    chans = [rec.channel(k) for k in keys]
    start = max(-0.02, max(c.t0_s for c in chans) + 0.002)
    end = min(DIAGNOSIS_WINDOW_END_S, min(c.end_s for c in chans) - 0.01)
    return (start, end)


def explain(d: Diagnosis) -> str:
    """One or two sentences a design reviewer can read."""
    base, final = d.ranking.baseline, d.ranking.final
    where = _windows_text(d.windows)
    if d.verdict == "none":
        best = d.ranking.comparisons[0] if d.ranking.comparisons else None
        text = (
            f"The paper's linear model explains this recording within its noise: {where}. "
            f"No candidate physics raised the evidence by the required log Bayes factor "
            f"of {d.rule.min_log_bf:g}"
        )
        if best:
            text += (
                f" (best: {mechanism_label(best['candidate'])}, {best['delta_log_evidence']:+.1f}"
            )
            if "delta_elpd" in best:
                text += (
                    f"; out of sample {best['delta_elpd']:+.1f} "
                    f"+/- {best['delta_elpd_se']:.1f} ELPD"
                )
            text += ")"
        return text + "."
    ext = get_extension(d.ranking.verdict)
    delta, se = elpd_difference(final, base)
    agree = sum(w.phase == ext.phase or ext.phase == "whole_pulse" for w in d.windows)
    phase_text = (
        f"{agree} of {len(d.windows)} located windows lie in the {ext.phase} phase "
        "where this mechanism shows"
        if d.windows
        else f"no window was located, so the evidence is spread over the pulse "
        f"(the mechanism shows in the {ext.phase} phase)"
    )
    names = " and ".join(mechanism_label(e).replace("_", " ") for e in d.ranking.mechanisms)
    gains = loglik_breakdown(final, base)
    decided = max(gains.items(), key=lambda kv: kv[1])
    means = {k: v["mean"] for k, v in _param_stats(final, extension_only=True).items()}
    added = "it" if len(d.ranking.mechanisms) == 1 else "them"
    first_step = {r["extension"]: r["delta_log_evidence"] for r in d.ranking.candidate_table()}
    return " ".join(
        [
            f"The paper's linear model misses {names}: {ext.meaning}. {where.capitalize()}; "
            f"{phase_text}. Adding {added} raises the log evidence by "
            f"{log_bayes_factor(final, base):.1f} (most of the gain from {decided[0]}: "
            f"{decided[1]:+.1f}), improves the out-of-sample fit by {delta:.1f} +/- {se:.1f} "
            f"ELPD and changes the RMSE from {checks.rmse(base):.1f} to "
            f"{checks.rmse(final):.1f} m/s^2.",
            *measurement_caveats(d.ranking.mechanisms, means, earliest_departure(d.extras)),
            *onset_equivalence_caveat(d.ranking.mechanisms, first_step),
            *reduced_form_note(d.ranking.comparisons, first_step),
            *front_force_caveat(d.predicted),
            *bound_caveat(final),
            *second_name_caveat(d.ranking),
        ]
    )


#: Share of a parameter's physical range (``ParameterSpec.lower`` to ``upper``) within
#: which the far end of its 90% interval counts as against that bound (bound_caveat).
BOUND_SHARE = 0.025


def bound_caveat(fit: CandidateFit) -> list[str]:
    """A caution for each extension parameter whose posterior sits against a bound.

    A bound of an extension's parameter is its form's physical range (a bumper system
    crushes at most 0.4 m at no force, a sensor lags at most 5 ms). A 90% interval that
    reaches within :data:`BOUND_SHARE` of the range from a bound that is not the
    parameter's neutral value says the data ask for more than the form can physically
    be: the form is likely standing in for physics it does not describe (on v10146's
    compartment channel alone, a soft front of 383 mm [359, 398] holds the permanent
    crush that plastic unloading holds once the engine channel is fitted;
    docs/diagnosis.md#the-verdicts-cautions). Bounds at the neutral value (no effect)
    are not cautioned: a posterior there says the effect is small.
    """
    n_model = fit.likelihood.n_model
    draws = fit.theta_draws if fit.theta_draws is not None else fit.theta_map[None, :]
    q05, q95 = np.quantile(draws[:, 4:n_model], [0.05, 0.95], axis=0)
    return [
        f"Caution: {spec.name} ({spec.meaning}) sits against its {side} bound of "
        f"{spec.upper if side == 'upper' else spec.lower:g} {spec.unit} (90% interval "
        f"[{lo:.3g}, {hi:.3g}]): the data ask for more than this form can physically give, "
        "so it may stand in for physics it does not describe; read its predictions, and "
        "the crush it keeps, with care (docs/diagnosis.md#the-verdicts-cautions)."
        for spec, side, lo, hi in bounds_reached(fit.space.specs[4:n_model], q05, q95)
    ]


def bounds_reached(
    specs: Sequence[ParameterSpec], q05: Sequence[float], q95: Sequence[float]
) -> list[tuple[ParameterSpec, str, float, float]]:
    """The parameters whose 90% interval ``[q05, q95]`` sits against a non-neutral bound.

    Parameters
    ----------
    specs : sequence of ParameterSpec, length p
    q05, q95 : sequence of float, length p
        Each parameter's posterior 5% and 95% quantiles.

    Returns
    -------
    list of (spec, side, q05, q95)
        ``side`` is ``"upper"`` or ``"lower"``: the far end of the interval lies within
        :data:`BOUND_SHARE` of the range from that bound, which is not ``spec.neutral``.
    """
    out = []
    for spec, lo, hi in zip(specs, q05, q95, strict=True):
        slack = BOUND_SHARE * (spec.upper - spec.lower)
        for side, bound, end in (("upper", spec.upper, hi), ("lower", spec.lower, lo)):
            if bound != spec.neutral and abs(end - bound) <= slack:
                out.append((spec, side, float(lo), float(hi)))
    return out


def second_name_caveat(ranking: Ranking) -> list[str]:
    """How far the second name of a named pair goes, from the development sets' record.

    The verdict (the pair's stronger member) is the claim the decision rule was fixed
    for; the second name comes from the best of some thirty pairs, and on the
    development sets it was mostly a second flexible form fitting what the lumped
    model cannot represent (:data:`~bayescrash.diagnosis.ranking.SECOND_NAME_RECORD`).
    """
    if len(ranking.mechanisms) < 2:
        return []
    step = ranking.comparisons[-1]
    row = second_name_record(step["delta_log_evidence"])
    if row is None:
        return []
    lo, hi, n, k = row
    span = f"above {lo:g}" if hi == float("inf") else f"of {lo:g}-{hi:g}"
    return [
        f"The second name, {mechanism_label(ranking.mechanisms[1]).replace('_', ' ')}, "
        "is the weaker claim: "
        f"the pair's log Bayes factor over the best single is "
        f"{step['delta_log_evidence']:.1f}, and on the development sets a second name at "
        f"a log Bayes factor {span} was in the car for {k} of {n} pairs named "
        "(docs/diagnosis.md#how-far-a-second-name-goes)."
    ]


#: Largest CFC60 peak deceleration (m/s^2) of the model's front mass read as a car's:
#: 300 g, 1.4 times the largest posterior median of 15 development cars (truthsim seed
#: 77, compartment channel: 79-216 g; the lumped front, engine and crushing structure,
#: peaks above an engine channel's 31-156 g) and 2.8 times v10146's engine channel
#: (107 g). Beyond it the front's force, and so the barrier force, is the model's, not
#: a structure's (front_force_caveat).
FRONT_DECEL_CAUTION_MPS2 = 300.0 * G0


def front_force_caveat(predicted: dict) -> list[str]:
    """A caution when the final model's front mass decelerates as no car's front does.

    With only the compartment recorded, the lumped front mass's force is seen through
    the link alone, so a posterior mode can put a barrier force behind the pulse that no
    structure gives (on v10146 resampled to 12.5 kHz, before the likelihood's
    front-deceleration bound: a soft front whose damper engages at the impact speed,
    1.75 MN; docs/reliability.md#a-full-test-download). The bound makes such a mode
    costly, not impossible (and ``--no-front-bound`` removes it), so the caution stays.
    The check reads ``predicted["front_mass_peak_decel_mps2"]`` (posterior median,
    CFC60).
    """
    peak = predicted.get("front_mass_peak_decel_mps2")
    if peak is None or not peak > FRONT_DECEL_CAUTION_MPS2:
        return []
    force = predicted.get("barrier_force_peak_N", float("nan"))
    return [
        f"Caution: the model's front mass decelerates at {peak / G0:.0f} g (CFC60, posterior "
        f"median), beyond the {FRONT_DECEL_CAUTION_MPS2 / G0:.0f} g a car's front reaches "
        "(the model's front mass on simulated cars: 79-216 g; the engine channel of NHTSA "
        f"test 10146: 107 g): its barrier force peak of {force / 1e3:.0f} kN is the "
        "model's, not the structure's. "
        "Fit an engine accelerometer too (--channel ID:m1, e.g. 95:m1 on v10146) to pin "
        "the front's force down."
    ]


#: Two onset explanations whose first-step log Bayes factors lie within this many nats
#: are reported as not told apart by the recording (onset_equivalence_caveat).
ONSET_TIE_NATS = 2.0
#: The two laws that give the same accelerations: a clock that starts ``tau`` early and
#: a front that crushes ``v0 tau`` before it carries force.
ONSET_TWINS = ("time_offset", "soft_front")


def onset_equivalence_caveat(mechanisms: Sequence[str], first_step: dict[str, float]) -> list[str]:
    """A sentence when a time offset and a soft front explain the recording equally well.

    Over its soft depth a soft front carries no force, so its accelerations are those
    of a contact ``depth / v0`` late; only the crush (the static crush profile, when it
    is evidence) and the trigger's record tell them apart
    (docs/physics.md#soft_front--the-bumper-system-crushes-first).

    Parameters
    ----------
    mechanisms : sequence of str
        Extensions named, in order.
    first_step : dict of str to float
        Log Bayes factor of each first-step candidate over the linear model.

    Returns
    -------
    list of str
        One sentence, or empty.
    """
    named = [m for m in ONSET_TWINS if m in mechanisms]
    if len(named) != 1 or not all(m in first_step for m in ONSET_TWINS):
        return []
    chosen = named[0]
    other = ONSET_TWINS[1 - ONSET_TWINS.index(chosen)]
    gap = first_step[chosen] - first_step[other]
    if abs(gap) > ONSET_TIE_NATS:
        return []
    return [
        f"Note: a {mechanism_label(other).replace('_', ' ')} explains the accelerations "
        f"as well (first-step log Bayes factor {first_step[other]:+.1f} against "
        f"{first_step[chosen]:+.1f}): a front that crushes before it carries force and a "
        "contact later than the recording's zero give the same pulse. The static crush "
        "and the trigger's record tell them apart; the predicted permanent crush counts "
        "the soft depth only with the soft front."
    ]


def reduced_form_note(comparisons: Sequence[dict], first_step: dict[str, float]) -> list[str]:
    """A sentence when the selection named a simpler candidate in a form's place.

    A soft front of vanishing depth is a contact separation (below its depth it never
    carries force); when contact separation alone scores within the bar of it, the
    selection names the separation (``ranking._prefer_reduced``, which records the
    step with ``replaces``; docs/diagnosis.md#the-decision-rule).

    Parameters
    ----------
    comparisons : sequence of dict
        The selection's steps (``Ranking.comparisons``).
    first_step : dict of str to float
        Log Bayes factor of each first-step candidate over the linear model.

    Returns
    -------
    list of str
        One sentence, or empty.
    """
    step = next((c for c in comparisons if "replaces" in c), None)
    if step is None:
        return []
    form, simpler = step["replaces"], step["candidate"]
    return [
        f"Note: {mechanism_label(simpler).replace('_', ' ')} is named in place of "
        f"{mechanism_label(form).replace('_', ' ')}, which contains it as a limit and is "
        f"not decisively better alone (first-step log Bayes factor "
        f"{first_step[simpler]:+.1f} against {first_step[form]:+.1f}): a soft front "
        "carries no tension below its depth, so a car that springs back past it leaves "
        "the wall; the rest of its gain is a short onset."
    ]


#: Longest delay (s) between first contact and the compartment's pulse that a front can
#: make on its own, building its force over the first millimetres of crush (v10146's
#: crossmember leaves its pre-contact noise 3.8 ms after time zero; truthsim's body
#: about 3.3 ms after contact). A fitted late contact or sensor lag this short is also
#: that onset, which the paper's model cannot show (docs/diagnosis.md#the-decision-rule).
ONSET_DELAY_S = 0.005


def measurement_caveats(
    mechanisms: Sequence[str], params: dict[str, float], departure_s: float | None = None
) -> list[str]:
    """Cautions for named mechanisms of the recording that the pulse's shape also explains.

    Parameters
    ----------
    mechanisms : sequence of str
        The mechanisms named, in order.
    params : dict of str to float
        Posterior means of the final model's parameters (``t_offset_s``,
        ``filter_tau_s``).
    departure_s : float, optional
        Earliest time by which a fitted channel has left its pre-contact noise
        (:func:`bayescrash.signal.noise.departure_time`); a contact after it is
        impossible.

    Returns
    -------
    list of str
        One sentence per mechanism concerned (empty when none is).
    """
    out = []
    tau = params.get("t_offset_s")
    if (
        "time_offset" in mechanisms
        and tau is not None
        and departure_s is not None
        and tau > departure_s
    ):
        out.append(
            f"Caution: the time offset puts first contact {1e3 * tau:.1f} ms after the "
            f"recording's zero, but the recording has left its pre-contact noise by "
            f"{1e3 * departure_s:.1f} ms, and a car cannot decelerate before it touches the "
            "barrier: the offset stands in for a pulse shape the model lacks (on simulated "
            "plastic-unloading cars it reached +5 to +8 ms against a visible onset of 2-4 ms), "
            "not for a clock fault."
        )
    elif "time_offset" in mechanisms and tau is not None and 0.0 < tau <= ONSET_DELAY_S:
        out.append(
            f"Caution: the time offset puts first contact {1e3 * tau:.1f} ms after the "
            f"recording's zero, and a front that builds its force over its first millimetres "
            f"of crush delays the pulse as much (up to {1e3 * ONSET_DELAY_S:.0f} ms), which the "
            "paper's model cannot show (its damper pushes c1 v0 at contact; a soft front "
            "delays it with the crush counted): check the trigger before reading this as a "
            "clock fault."
        )
    lag = params.get("filter_tau_s")
    if "sensor_filter" in mechanisms and lag is not None and lag <= ONSET_DELAY_S:
        out.append(
            f"Caution: a {1e3 * lag:.1f} ms sensor lag also stands in for a front whose force "
            "rises over a few ms, which the paper's model cannot show: check the channel's "
            "filtering (a first-order lag within SAE J211's CFC60 tolerance is at most "
            "1.35 ms) before reading this as a sensor fault."
        )
    return out


def _windows_text(windows: list[MismatchWindow]) -> str:
    if not windows:
        return "no time window leaves the noise band beyond the 1% false-alarm threshold"
    parts = [f"{1000 * w.start_s:.0f}-{1000 * w.end_s:.0f} ms ({w.phase})" for w in windows[:4]]
    return "the recording leaves the model's band at " + ", ".join(parts)
