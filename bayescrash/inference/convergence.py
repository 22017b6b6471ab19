"""Convergence diagnostics and conversion of ensemble runs to ArviZ InferenceData.

The convergence rule is :data:`RULE`. See docs/calibration.md#the-convergence-rule.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field

import numpy as np

from bayescrash.errors import ConvergenceWarning
from bayescrash.inference.likelihood import FRONT_DECEL_GROUP
from bayescrash.inference.summary import SCHEMA_STATS, describe

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)  # arviz 0.23 announces its 1.0 refactor
    import arviz as az


@dataclass(frozen=True)
class ConvergenceRule:
    """When a run counts as converged (docs/calibration.md).

    Attributes
    ----------
    rhat_max : float
        Largest acceptable rank-normalised split R-hat (exclusive).
    ess_min : float
        Smallest acceptable bulk effective sample size (exclusive).
    tau_multiple : float
        Required chain length in integrated autocorrelation times.
    """

    rhat_max: float = 1.01
    ess_min: float = 400.0
    tau_multiple: float = 50.0

    def mixed(self, stats: dict[str, np.ndarray]) -> bool:
        """Whether every parameter meets the R-hat and ESS limits (:func:`chain_stats`)."""
        return bool(
            np.all(stats["rhat"] < self.rhat_max) and np.all(stats["ess_bulk"] > self.ess_min)
        )

    def long_enough(self, n_steps: int, tau_max: float) -> bool:
        """Whether ``n_steps`` is at least ``tau_multiple`` autocorrelation times."""
        return not n_steps < self.tau_multiple * tau_max

    def describe(self) -> str:
        """The rule in words (help texts and reports)."""
        return (
            f"R-hat < {self.rhat_max:g}, bulk ESS > {self.ess_min:.0f} and a chain "
            f"{self.tau_multiple:.0f} autocorrelation times long"
        )


#: The package's convergence rule.
RULE = ConvergenceRule()
#: Largest number of draws for which the posterior predictive is stored.
MAX_PREDICTIVE_DRAWS = 4000


def chain_stats(draws: np.ndarray) -> dict[str, np.ndarray]:
    """R-hat and bulk/tail ESS of each parameter.

    Parameters
    ----------
    draws : ndarray, shape (n_chains, n_draws, n_dim)

    Returns
    -------
    dict with ``"rhat"``, ``"ess_bulk"``, ``"ess_tail"``, each shape (n_dim,)
    """
    out: dict[str, list[float]] = {"rhat": [], "ess_bulk": [], "ess_tail": []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.filterwarnings("ignore", "More chains", UserWarning)
        for j in range(draws.shape[2]):
            x = draws[:, :, j]
            out["rhat"].append(float(az.rhat(x)))
            out["ess_bulk"].append(float(az.ess(x, method="bulk")))
            out["ess_tail"].append(float(az.ess(x, method="tail")))
    return {
        k: np.nan_to_num(np.array(v), nan=np.inf if k == "rhat" else 0.0) for k, v in out.items()
    }


@dataclass(frozen=True)
class ConvergenceReport:
    """Diagnostics of one run.

    Attributes
    ----------
    names : tuple of str
    rhat, ess_bulk, ess_tail, tau : dict of str to float
    n_steps, burn, thin, n_walkers : int
    acceptance_mean : float
    converged : bool
    reasons : tuple of str
        Why the run is not converged (empty when it is).
    """

    names: tuple[str, ...]
    rhat: dict[str, float]
    ess_bulk: dict[str, float]
    ess_tail: dict[str, float]
    tau: dict[str, float]
    n_steps: int
    burn: int
    thin: int
    n_walkers: int
    acceptance_mean: float
    converged: bool
    reasons: tuple[str, ...] = field(default_factory=tuple)

    @property
    def rhat_max(self) -> float:
        """Largest R-hat over parameters."""
        return max(self.rhat.values())

    @property
    def ess_bulk_min(self) -> float:
        """Smallest bulk ESS over parameters."""
        return min(self.ess_bulk.values())

    @property
    def tau_max(self) -> float:
        """Largest integrated autocorrelation time (steps)."""
        return max(self.tau.values())

    def message(self) -> str:
        """One paragraph for the terminal."""
        head = "converged" if self.converged else "NOT CONVERGED"
        text = (
            f"sampler {head}: R-hat max {self.rhat_max:.4f}, bulk ESS min {self.ess_bulk_min:.0f}, "
            f"{self.n_steps} steps = {self.n_steps / self.tau_max:.1f} tau (tau max "
            f"{self.tau_max:.1f}), acceptance {self.acceptance_mean:.2f}"
        )
        return text + ("" if self.converged else "; " + "; ".join(self.reasons))

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {
            "converged": self.converged,
            "rhat_max": self.rhat_max,
            "ess_bulk_min": self.ess_bulk_min,
            "rhat": self.rhat,
            "ess_bulk": self.ess_bulk,
            "ess_tail": self.ess_tail,
            "tau": self.tau,
            "n_steps": self.n_steps,
            "burn": self.burn,
            "thin": self.thin,
            "n_walkers": self.n_walkers,
            "acceptance_mean": self.acceptance_mean,
            "reasons": list(self.reasons),
        }


def assess_convergence(
    chain, names: tuple[str, ...], rule: ConvergenceRule = RULE
) -> ConvergenceReport:
    """Apply ``rule`` to a :class:`~bayescrash.inference.sampler.ChainResult`."""
    kept, _ = chain.kept()
    stats = chain_stats(kept)
    reasons = []
    bad_r = [n for n, r in zip(names, stats["rhat"], strict=False) if not r < rule.rhat_max]
    bad_e = [n for n, e in zip(names, stats["ess_bulk"], strict=False) if not e > rule.ess_min]
    tau_max = float(np.max(chain.tau))
    if bad_r:
        reasons.append(f"R-hat >= {rule.rhat_max} for {', '.join(bad_r)}")
    if bad_e:
        reasons.append(f"bulk ESS <= {rule.ess_min:.0f} for {', '.join(bad_e)}")
    if not rule.long_enough(chain.n_steps, tau_max):
        reasons.append(
            f"chain is {chain.n_steps / tau_max:.1f} tau long (< {rule.tau_multiple:.0f})"
        )
    return ConvergenceReport(
        names,
        dict(zip(names, map(float, stats["rhat"]), strict=False)),
        dict(zip(names, map(float, stats["ess_bulk"]), strict=False)),
        dict(zip(names, map(float, stats["ess_tail"]), strict=False)),
        dict(zip(names, map(float, chain.tau), strict=False)),
        chain.n_steps,
        chain.burn,
        chain.thin,
        chain.chain.shape[1],
        float(np.mean(chain.acceptance)),
        not reasons,
        tuple(reasons),
    )


def warn_if_not_converged(report: ConvergenceReport) -> None:
    """Emit a :class:`ConvergenceWarning` when the rule fails."""
    if not report.converged:
        warnings.warn(report.message(), ConvergenceWarning, stacklevel=2)


def _replicates(likelihood, theta, preds, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Posterior-predictive replicates: prediction plus simulated noise, by channel."""
    out = {}
    for ch in likelihood.channels:
        mu = preds[ch.obs.name]
        params = likelihood.noise_parameters(theta, ch)
        rows = [
            ch.noise.simulate(rng, mu.shape[1], {k: float(v[i]) for k, v in params.items()})
            for i in range(mu.shape[0])
        ]
        out[ch.obs.name] = mu + np.stack(rows)
    return out


def to_inference_data(
    chain, space, likelihood, rng: np.random.Generator, attrs: dict | None = None
) -> az.InferenceData:
    """ArviZ InferenceData of a run.

    Groups: ``posterior`` (physical units, parameter names, chains = walkers),
    ``log_likelihood`` (pointwise, one variable per channel with a ``time_<name>``
    dimension; ``static_crush`` when used), ``sample_stats`` (``lp``,
    ``acceptance_rate``), ``observed_data`` (filtered, decimated data),
    ``posterior_predictive`` (``<name>`` replicates with the fitted noise and
    ``<name>_model`` noise-free model predictions; thinned to at most
    :data:`MAX_PREDICTIVE_DRAWS` draws).
    """
    kept_u, kept_lp = chain.kept()
    n_chain, n_draw, n_dim = kept_u.shape
    theta, _ = space.from_unconstrained(kept_u.reshape(-1, n_dim))
    pointwise, preds, scalars = likelihood.evaluate_batched(theta)
    preds.update({f"{k}_pred": v[:, None] for k, v in scalars.items()})

    def shape(a: np.ndarray) -> np.ndarray:
        return a.reshape(n_chain, n_draw, *a.shape[1:])

    posterior = {n: shape(theta[:, j]) for j, n in enumerate(space.names)}
    dims, coords, observed = {}, {}, {}
    for ch in likelihood.channels:
        dim = f"time_{ch.obs.name}"
        for var in (ch.obs.name, f"{ch.obs.name}_model"):
            dims[var] = [dim]
        coords[dim] = ch.times
        observed[ch.obs.name] = ch.data
        if ch.velocity is not None:
            vel = ch.velocity
            dims[vel.name] = dims[f"{vel.name}_model"] = [f"time_{vel.name}"]
            coords[f"time_{vel.name}"] = vel.times
            observed[vel.name] = vel.data
    # the front-deceleration bound is prior knowledge, not data: not a likelihood term
    pointwise.pop(FRONT_DECEL_GROUP, None)
    if likelihood.crush_observed_m is not None:
        dims["static_crush"] = ["crush_obs"]
        observed["static_crush"] = np.array([likelihood.crush_observed_m])
    step = max(1, int(np.ceil(n_draw * n_chain / MAX_PREDICTIVE_DRAWS)))
    sub = np.arange(n_chain * n_draw).reshape(n_chain, n_draw)[:, ::step].reshape(-1)
    n_sub = sub.size // n_chain
    reps = _replicates(likelihood, theta[sub], {k: v[sub] for k, v in preds.items()}, rng)
    predictive = {k: v.reshape(n_chain, n_sub, -1) for k, v in reps.items()}
    for ch in likelihood.channels:
        predictive[f"{ch.obs.name}_model"] = preds[ch.obs.name][sub].reshape(n_chain, n_sub, -1)
        if ch.velocity is not None:
            name = ch.velocity.name
            predictive[f"{name}_model"] = preds[name][sub].reshape(n_chain, n_sub, -1)
    for k in (k for k in preds if k.endswith("_pred")):
        predictive[k[: -len("_pred")]] = preds[k][sub].reshape(n_chain, n_sub)
    acc = np.broadcast_to(chain.acceptance[:, None], (n_chain, n_draw)).copy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        warnings.filterwarnings("ignore", "More chains", UserWarning)  # short runs
        return az.from_dict(
            posterior=posterior,
            log_likelihood={k: shape(v) for k, v in pointwise.items()},
            sample_stats={"lp": kept_lp, "acceptance_rate": acc},
            observed_data=observed,
            posterior_predictive=predictive,
            coords=coords,
            dims=dims,
            attrs={
                k: v if isinstance(v, int | float | str) else json.dumps(v)
                for k, v in (attrs or {}).items()
            },
        )


def summarize(idata: az.InferenceData, names: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """``{name: {"mean", "sd", "q05", "q95"}}`` of posterior variables (physical units)."""
    return {n: describe(np.asarray(idata.posterior[n]), SCHEMA_STATS) for n in names}
