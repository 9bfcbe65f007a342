"""Global sensitivity of the energy ranking: which uncertain parameters decide it.

The soil Monte Carlo (:mod:`roverpath.evaluation.uncertainty`) says *how much* the candidates'
energies spread; this module says *which* of the uncertain parameters
(:mod:`roverpath.evaluation.model_parameters`) make them spread, and which ones decide whether
the least-energy candidate stays the least-energy one. It has two pure functions around SALib:

* :func:`design` — the parameter values of every run, one mapping ``name → value`` per run;
* :func:`analyse` — the indices of each output (a list of values, one per design row, in the
  design's order), with SALib's bootstrap confidence intervals.

Input ranges (:func:`input_ranges`). Every varied parameter is uniform on a stated interval
around its nominal value, clipped to the parameter's valid range:

* a soil parameter with a default spread (:data:`roverpath.terramechanics.uncertainty.\
DEFAULT_SPREADS`): the central 90 % of that spread — ``nominal · exp(±1.645 σ)`` for a
  lognormal spread, ``nominal ± 1.645 σ`` for a normal one;
* the model coefficients, by this module's own half-widths (:data:`MODEL_HALF_WIDTHS`, roverpath's
  assumptions, not measurements): the rebound ratio λ ± 0.1, the θm coefficients a0 ± 0.05
  and a1 ± 0.05, the drive gear efficiency ± 0.1, the drivers' idle power ± 50 % and the
  centre-of-mass height ± 10 %.

The sensitivity keeps these ranges even when a Monte Carlo spread exists for a model parameter:
a uniform interval is what the Sobol and Morris designs are built on, and the indices answer "over
these stated intervals". A parameter whose interval has zero width (a cohesion of 0 Pa, say,
under a multiplicative spread) cannot be varied and is listed as held fixed.

Method (:func:`resolve_method`): ``auto`` takes Sobol' first- and total-order indices (Saltelli's
scheme as SALib implements it, no second order: ``N (D + 2)`` runs for ``D`` parameters) when
``N ≥ 16`` (:data:`SOBOL_MIN_SAMPLES`), and Morris elementary effects (``N`` trajectories,
``N (D + 1)`` runs, 4 levels) below that, where Sobol' estimates would be mostly noise. Sobol'
needs ``N`` a power of two (the convergence of the Sobol' sequence holds only there).

Failed runs. SALib needs every output of every row. A run that does not reach the goal has no
comparable energy, so the rows are grouped as the design builds them — a Sobol' block (one base
point and its ``D + 1`` cross-samples) or a Morris trajectory (``D + 1`` rows) — and a group with
any non-reaching run, for the output in question, is excluded whole; the analysis uses the
remaining groups (``samples_used``) and reports how many groups and runs were excluded. An output
with fewer than 2 complete groups gets no indices (``indices`` None, with the reason). This is
an exclusion, not an imputation: the indices are those of the energy *given that the run
reached*, and a parameter that mostly decides *whether* a run reaches shows up only through the
exclusion count.

Outputs (:func:`output_series`): each candidate's energy (Wh) and the energy gap between the
two best candidates by nominal energy among those whose nominal run reached,
``gap = E(second) − E(best)`` per run; a run with a negative gap swaps the ranking, and
``ranking_swaps`` counts such runs. The parameters that decide the ranking
(:func:`deciding_parameters`) are those with a total-order index of the gap ≥ 0.1 (Morris:
μ* ≥ 10 % of the largest μ*), largest first, at least the largest one.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from roverpath.errors import InputError
from roverpath.terramechanics.uncertainty import DEFAULT_SPREADS

from .model_parameters import PARAMETER_NAMES, PARAMETERS, clip, require_known

Method = Literal["auto", "sobol", "morris"]
METHODS: tuple[str, ...] = ("auto", "sobol", "morris")

#: ``auto`` takes Sobol' from this many base samples on, Morris below.
SOBOL_MIN_SAMPLES = 16
#: The most runs one request may ask per candidate (each is a full simulation).
MAX_RUNS_PER_CANDIDATE = 2048
#: Morris levels (the grid of each parameter's interval: 0, 1/3, 2/3, 1).
MORRIS_LEVELS = 4
#: The z of a central 90 % interval of a normal distribution.
Z90 = 1.6448536269514722
#: Total-order index of the gap at or above which a parameter decides the ranking.
DECIDING_ST = 0.1

#: The sensitivity's own half-widths of the model coefficients: ``("abs", h)`` is nominal ± h,
#: ``("rel", f)`` nominal · (1 ± f). roverpath's assumptions (module docstring).
MODEL_HALF_WIDTHS: dict[str, tuple[Literal["abs", "rel"], float]] = {
    "rebound_ratio": ("abs", 0.1),
    "theta_m_a0": ("abs", 0.05),
    "theta_m_a1": ("abs", 0.05),
    "drive_gear_efficiency": ("abs", 0.1),
    "idle_power_w": ("rel", 0.5),
    "com_height_m": ("rel", 0.1),
}

#: Every name with a default interval, in draw order (what ``parameters`` defaults to).
DEFAULT_PARAMETERS: tuple[str, ...] = tuple(
    n for n in PARAMETER_NAMES if n in MODEL_HALF_WIDTHS or DEFAULT_SPREADS.get(n) is not None
)


@dataclass(frozen=True)
class SensitivitySpec:
    """What a request asks: ``samples`` (Sobol' base samples N, or Morris trajectories), the
    ``seed`` of the design and of the bootstrap, the ``method`` and the ``parameters`` to vary
    (None: :data:`DEFAULT_PARAMETERS`)."""

    samples: int
    seed: int = 0
    method: str = "auto"
    parameters: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        n = self.samples
        if isinstance(n, bool) or not isinstance(n, int):
            raise InputError(
                f"sensitivity samples must be an integer, got {n!r}.", field="sensitivity.samples"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(
                f"sensitivity seed must be an integer ≥ 0, got {self.seed!r}.",
                field="sensitivity.seed",
            )
        if self.method not in METHODS:
            raise InputError(
                f"sensitivity method must be one of {', '.join(METHODS)}, got {self.method!r}.",
                field="sensitivity.method",
            )
        if self.parameters is not None:
            if isinstance(self.parameters, str) or not all(
                isinstance(p, str) for p in self.parameters
            ):
                raise InputError(
                    "sensitivity parameters must be a list of parameter names.",
                    field="sensitivity.parameters",
                )
            require_known(self.parameters, field="sensitivity.parameters")
            if len(set(self.parameters)) != len(self.parameters):
                raise InputError(
                    "sensitivity parameters name a parameter twice.",
                    field="sensitivity.parameters",
                )
            if len(self.parameters) < 1:
                raise InputError(
                    "sensitivity parameters must name at least one parameter.",
                    field="sensitivity.parameters",
                )
        method = self.resolved_method
        if n < 2:
            raise InputError(
                f"sensitivity samples must be ≥ 2, got {n}.", field="sensitivity.samples"
            )
        if method == "sobol" and n & (n - 1):
            raise InputError(
                f"Sobol' sampling needs samples a power of two (16, 32, 64 …), got {n}.",
                field="sensitivity.samples",
            )
        runs = self.runs_per_candidate
        if runs > MAX_RUNS_PER_CANDIDATE:
            raise InputError(
                f"this sensitivity analysis would drive each candidate {runs} times "
                f"({method}, {n} samples, {len(self.names)} parameters); at most "
                f"{MAX_RUNS_PER_CANDIDATE}. Ask fewer samples or parameters.",
                field="sensitivity.samples",
            )

    @property
    def names(self) -> tuple[str, ...]:
        """The parameters asked for, in draw order (before any zero-width one is held)."""
        asked = DEFAULT_PARAMETERS if self.parameters is None else self.parameters
        return tuple(n for n in PARAMETER_NAMES if n in asked)

    @property
    def resolved_method(self) -> str:
        return resolve_method(self.method, self.samples)

    @property
    def runs_per_candidate(self) -> int:
        """The design's rows (an upper bound when a zero-width parameter is held fixed)."""
        d = len(self.names)
        return self.samples * (d + 2 if self.resolved_method == "sobol" else d + 1)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SensitivitySpec:
        if not isinstance(d, Mapping):
            raise InputError(
                'sensitivity must be an object such as {"samples": 64, "seed": 0}.',
                field="sensitivity",
            )
        known = {"samples", "seed", "method", "parameters"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(
                f"unknown sensitivity option(s) {', '.join(unknown)}; known: "
                f"{', '.join(sorted(known))}.",
                field="sensitivity",
            )
        if "samples" not in d:
            raise InputError("sensitivity needs 'samples'.", field="sensitivity.samples")
        params = d.get("parameters")
        if params is not None and (isinstance(params, str) or not isinstance(params, Sequence)):
            raise InputError(
                "sensitivity parameters must be a list of parameter names.",
                field="sensitivity.parameters",
            )
        return cls(
            samples=d["samples"],
            seed=d.get("seed", 0),
            method=d.get("method", "auto"),
            parameters=None if params is None else tuple(params),
        )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"samples": self.samples, "seed": self.seed, "method": self.method}
        if self.parameters is not None:
            out["parameters"] = list(self.parameters)
        return out


def resolve_method(method: str, samples: int) -> str:
    """``sobol`` or ``morris``: ``auto`` is Sobol' from :data:`SOBOL_MIN_SAMPLES` samples on."""
    if method == "auto":
        return "sobol" if samples >= SOBOL_MIN_SAMPLES else "morris"
    return method


def input_range(name: str, nominal: float) -> tuple[float, float]:
    """The uniform interval ``name`` is varied on around ``nominal`` (module docstring)."""
    if name in MODEL_HALF_WIDTHS:
        kind, h = MODEL_HALF_WIDTHS[name]
        half = h if kind == "abs" else abs(nominal) * h
        low, high = nominal - half, nominal + half
    else:
        spread = DEFAULT_SPREADS.get(name)
        if spread is None:
            raise InputError(
                f"{name} has no default spread, so the sensitivity analysis has no interval "
                f"to vary it on; vary one of {', '.join(DEFAULT_PARAMETERS)}.",
                field="sensitivity.parameters",
            )
        if spread.distribution == "lognormal":
            low, high = nominal * math.exp(-Z90 * spread.std), nominal * math.exp(Z90 * spread.std)
        else:
            low, high = nominal - Z90 * spread.std, nominal + Z90 * spread.std
    return clip(name, low), clip(name, high)


def input_ranges(
    spec: SensitivitySpec, nominal: Mapping[str, float]
) -> dict[str, tuple[float, float]]:
    """The interval of every parameter the design varies (zero-width ones left out)."""
    out = {}
    for name in spec.names:
        low, high = input_range(name, float(nominal[name]))
        if high > low:
            out[name] = (low, high)
    if not out:
        raise InputError(
            "none of the sensitivity parameters can vary around this soil (every interval has "
            "zero width).",
            field="sensitivity.parameters",
        )
    return out


def held_fixed(spec: SensitivitySpec, nominal: Mapping[str, float]) -> list[str]:
    """The parameters asked for whose interval has zero width (kept at their nominal value)."""
    varied = input_ranges(spec, nominal)
    return [n for n in spec.names if n not in varied]


def _problem(ranges: Mapping[str, tuple[float, float]]) -> dict[str, Any]:
    return {
        "num_vars": len(ranges),
        "names": list(ranges),
        "bounds": [[lo, hi] for lo, hi in ranges.values()],
    }


def design(spec: SensitivitySpec, nominal: Mapping[str, float]) -> list[dict[str, float]]:
    """The parameter values of every run: Sobol' (scrambled, ``seed``) or Morris rows, each a
    mapping over the varied parameters (in draw order), for
    :func:`roverpath.evaluation.model_parameters.apply_values`. The same spec and intervals
    give the same rows (memoised: every job of a plan rebuilds its design)."""
    ranges = input_ranges(spec, nominal)
    bounds = tuple((n, lo, hi) for n, (lo, hi) in ranges.items())
    names = [n for n, _, _ in bounds]
    x = _sample(spec.resolved_method, spec.samples, spec.seed, bounds)
    return [{n: float(v) for n, v in zip(names, row, strict=True)} for row in x]


@functools.lru_cache(maxsize=16)
def _sample(
    method: str, samples: int, seed: int, bounds: tuple[tuple[str, float, float], ...]
) -> tuple[tuple[float, ...], ...]:
    problem = _problem({n: (lo, hi) for n, lo, hi in bounds})
    if method == "sobol":
        from SALib.sample import sobol as sobol_sample

        x = sobol_sample.sample(problem, samples, calc_second_order=False, seed=seed)
    else:
        from SALib.sample import morris as morris_sample

        x = morris_sample.sample(problem, samples, num_levels=MORRIS_LEVELS, seed=seed)
    return tuple(tuple(float(v) for v in row) for row in x)


def design_size(spec: SensitivitySpec, nominal: Mapping[str, float]) -> int:
    """The rows :func:`design` gives (``N (D + 2)`` Sobol', ``N (D + 1)`` Morris, D the
    parameters that can vary), without building it."""
    d = len(input_ranges(spec, nominal))
    return spec.samples * _group_size(spec.resolved_method, d)


def _group_size(method: str, d: int) -> int:
    return d + 2 if method == "sobol" else d + 1


def _round(x: Any) -> float | None:
    v = float(x)
    return round(v, 6) if math.isfinite(v) else None


def analyse(
    spec: SensitivitySpec,
    rows: Sequence[Mapping[str, float]],
    outputs: Mapping[str, Sequence[float | None]],
) -> dict[str, dict[str, Any]]:
    """The indices of each output (name → one value per row of ``rows``, None or NaN for a run
    without one), with SALib's 95 % bootstrap confidence half-widths (seeded by ``spec.seed``).

    Per output: ``method``, ``samples_used`` (complete Sobol' blocks or Morris trajectories),
    ``excluded_groups``, ``excluded_runs``, ``indices`` (parameter → ``S1``, ``S1_conf``, ``ST``,
    ``ST_conf`` for Sobol'; ``mu``, ``mu_star``, ``mu_star_conf``, ``sigma`` for Morris, in
    the output's unit per the parameter's whole interval) or None with ``reason``, and
    ``ranking`` (the parameters by ST, or μ*, largest first).
    """
    if not rows:
        raise InputError("the sensitivity design has no rows.", field="sensitivity")
    names = list(rows[0])
    d = len(names)
    method = spec.resolved_method
    size = _group_size(method, d)
    if len(rows) % size:
        raise InputError(
            f"{len(rows)} design rows are not whole groups of {size} ({method}, {d} parameters).",
            field="sensitivity",
        )
    x = np.array([[float(r[n]) for n in names] for r in rows], dtype=np.float64)
    out: dict[str, dict[str, Any]] = {}
    for key, values in outputs.items():
        y = np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
        if y.shape[0] != x.shape[0]:
            raise InputError(
                f"output {key} has {y.shape[0]} values for {x.shape[0]} design rows.",
                field="sensitivity",
            )
        complete = np.isfinite(y).reshape(-1, size).all(axis=1)
        keep = np.repeat(complete, size)
        used = int(complete.sum())
        block: dict[str, Any] = {
            "method": method,
            "samples_used": used,
            "excluded_groups": int((~complete).sum()),
            "excluded_runs": int((~np.isfinite(y)).sum()),
            "indices": None,
            "ranking": [],
        }
        if used < 2:
            block["reason"] = (
                f"only {used} complete group(s) of runs (a run that did not reach excludes its "
                "group); at least 2 are needed."
            )
            out[key] = block
            continue
        problem = {"num_vars": d, "names": names, "bounds": [[0.0, 1.0]] * d}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a constant output: 0/0 indices
            if method == "sobol":
                from SALib.analyze import sobol as sobol_analyse

                si = sobol_analyse.analyze(
                    problem, y[keep], calc_second_order=False, seed=spec.seed
                )
                indices = {
                    n: {
                        "S1": _round(si["S1"][j]),
                        "S1_conf": _round(si["S1_conf"][j]),
                        "ST": _round(si["ST"][j]),
                        "ST_conf": _round(si["ST_conf"][j]),
                    }
                    for j, n in enumerate(names)
                }
                order_key = "ST"
            else:
                from SALib.analyze import morris as morris_analyse

                si = morris_analyse.analyze(
                    problem, x[keep], y[keep], num_levels=MORRIS_LEVELS, seed=spec.seed
                )
                indices = {
                    n: {
                        "mu": _round(si["mu"][j]),
                        "mu_star": _round(si["mu_star"][j]),
                        "mu_star_conf": _round(si["mu_star_conf"][j]),
                        "sigma": _round(si["sigma"][j]),
                    }
                    for j, n in enumerate(names)
                }
                order_key = "mu_star"
        block["indices"] = indices
        block["ranking"] = sorted(names, key=lambda n: -(indices[n][order_key] or 0.0))
        out[key] = block
    return out


#: The output key of a candidate's energy, and of the gap between the two best.
def energy_key(label: str) -> str:
    return f"energy_wh:{label}"


GAP_KEY = "energy_gap_wh"


def best_two(nominal: Mapping[str, Mapping[str, Any]]) -> tuple[str, str] | None:
    """The two least-energy candidates among those whose nominal run reached (label → the
    run's ``status`` and ``energy_wh``), or None when fewer than two reached."""
    reached = sorted(
        (float(b["energy_wh"]), k)
        for k, b in nominal.items()
        if b.get("status") == "reached" and _finite(b.get("energy_wh"))
    )
    if len(reached) < 2:
        return None
    return reached[0][1], reached[1][1]


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _energy(r: Mapping[str, Any]) -> float | None:
    e: Any = r.get("energy_wh")
    return float(e) if r.get("status") == "reached" and _finite(e) else None


def output_series(
    runs: Mapping[str, Sequence[Mapping[str, Any]]], pair: tuple[str, str] | None
) -> dict[str, list[float | None]]:
    """The outputs to analyse from each candidate's runs (label → one record per design row,
    with ``status`` and ``energy_wh``): every candidate's energy (None where the run did not
    reach) and, given the ``pair`` (best, second), the gap ``E(second) − E(best)`` (None where
    either did not reach)."""
    out: dict[str, list[float | None]] = {
        energy_key(k): [_energy(r) for r in recs] for k, recs in runs.items()
    }
    if pair is not None:
        a, b = (out[energy_key(k)] for k in pair)
        out[GAP_KEY] = [
            None if ea is None or eb is None else eb - ea for ea, eb in zip(a, b, strict=True)
        ]
    return out


def deciding_parameters(block: Mapping[str, Any]) -> list[str]:
    """The parameters that decide an output (module docstring): ST ≥ 0.1 (Morris: μ* ≥ 10 %
    of the largest), largest first, at least the largest; [] without indices."""
    indices = block.get("indices")
    if not indices:
        return []
    ranking = list(block["ranking"])
    if block["method"] == "sobol":
        chosen = [n for n in ranking if (indices[n]["ST"] or 0.0) >= DECIDING_ST]
    else:
        top = indices[ranking[0]]["mu_star"] or 0.0
        chosen = [n for n in ranking if top > 0 and (indices[n]["mu_star"] or 0.0) >= 0.1 * top]
    return chosen or ranking[:1]


def summarise(
    spec: SensitivitySpec,
    nominal_values: Mapping[str, float],
    rows: Sequence[Mapping[str, float]],
    runs: Mapping[str, Sequence[Mapping[str, Any]]],
    nominal_runs: Mapping[str, Mapping[str, Any]],
) -> dict[str, Any]:
    """The ``sensitivity`` block of a result: the settings, the intervals, and per output its
    indices (:func:`analyse`) — each candidate's energy and, when two candidates reached in
    their nominal runs, the gap between the two best, with the parameters deciding it."""
    ranges = input_ranges(spec, nominal_values)
    pair = best_two(nominal_runs)
    series = output_series(runs, pair)
    analysed = analyse(spec, rows, series)
    outputs = []
    for label in runs:
        block = analysed[energy_key(label)]
        outputs.append({"output": "energy_wh", "candidate": label, **block})
    gap: dict[str, Any] | None = None
    if pair is not None:
        values = [v for v in series[GAP_KEY] if v is not None]
        gap = {
            "output": GAP_KEY,
            "best": pair[0],
            "second": pair[1],
            "ranking_swaps": sum(1 for v in values if v < 0),
            **analysed[GAP_KEY],
        }
        gap["deciding"] = deciding_parameters(gap)
        outputs.append(gap)
    return {
        **spec.to_dict(),
        "resolved_method": spec.resolved_method,
        "runs_per_candidate": len(rows),
        "parameters": [
            {
                "name": n,
                "unit": PARAMETERS[n].unit,
                "nominal": round(float(nominal_values[n]), 6),
                "low": round(lo, 6),
                "high": round(hi, 6),
            }
            for n, (lo, hi) in ranges.items()
        ],
        "held_fixed": [n for n in spec.names if n not in ranges],
        "outputs": outputs,
        "deciding": gap["deciding"] if gap is not None else [],
        "rule": (
            "uniform on the central 90 % of each soil spread and on stated intervals of the "
            "model coefficients; a Sobol' block or Morris trajectory with a run that did not "
            "reach is excluded from that output"
        ),
    }
