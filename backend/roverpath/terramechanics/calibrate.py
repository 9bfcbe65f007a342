"""Soil and model parameters fitted to single-wheel test-bed data (bounded least squares).

A single-wheel test bed drives one wheel at a set slip ratio s (and, on some beds, a set slip
angle β) under a set vertical load W and measures the drawbar pull, often also the axle torque,
the side force and the sinkage. For every row the model is the steady-state wheel of
Ishigami 2007 (Eqs. (1)–(9), :mod:`roverpath.terramechanics.contact`): the sinkage h at which
Fz(h; s, β) = W is solved, then Fx (drawbar pull), the torque, Fy and h are the predictions.
The parameters of the soil (:class:`~roverpath.terramechanics.soil.SoilParams`) are then
chosen to minimise the weighted residuals with ``scipy.optimize.least_squares`` (trust-region
reflective, bounded).

Model evaluation. The compiled model of :mod:`roverpath.terramechanics.fast` (16-point
Gauss–Legendre per contact segment; the tests hold it to the direct model) is evaluated for all
rows at once, and the sinkage of every row is found by bisection on (0, r]: Fz(0) = 0 < W, so a
root exists whenever Fz(r) ≥ W. A row whose load the wheel cannot carry before sinking to its
axle is evaluated at h = r, which makes its residuals large and steers the fit away.

Parameters and scaling (:data:`FIT_PARAMETERS`): the moduli kc, kφ, kx, ky are fitted as their
natural logarithms (they span decades and must stay positive); n, c, φ, λ, a0, a1 linearly,
divided by a typical magnitude. Each has bounds (the table in docs/terramechanics.md). The
per-radian shear moduli kx1, ky1 and the density are not fitted: they keep the start soil's
values.

Weighting. Each measured channel c (drawbar pull, torque, side force, sinkage) enters as
(prediction − measurement)/σ_c. σ_c is the channel's noise level: the caller's value where
given, else estimated from the data: a first fit weights each channel by the RMS of its
measured values (so channels of different units count alike), then σ_c is set to that fit's
RMS residual of the channel (corrected for the degrees of freedom, floored at 1e-9 of the
channel's RMS value) and the fit is repeated. With σ_c the noise, the weighted residuals have
unit variance and the standard errors below are in units of the data's own scatter.

Standard errors. From the Jacobian J of the weighted residuals at the solution in the scaled
space u: cov_u = s² (JᵀJ)⁻¹ with s² = Σ r² / (m − p) (m residuals, p free parameters),
computed through the singular value decomposition; transformed to the parameters by the delta
method (SE = value · SE_u for a logarithm, SE = scale · SE_u for a linear parameter).

Identifiability. After a fit, a free parameter is declared not identified by the data, in this
order: (1) the Jacobian is rank deficient (a singular value below 1e-8 of the largest): a
parameter no prediction depends on (a zero Jacobian column, e.g. ky when every row has β = 0),
else the one that dominates the weakest singular vector (e.g. kc, which at a single wheel width
enters only through kc/b + kφ); (2) its correlation with another free parameter exceeds
``max_correlation`` (0.999, a variance inflation 1/(1 − ρ²) of 500) in magnitude and its relative
standard error is the larger of the pair's; (3) its relative standard error exceeds
``max_relative_se`` (0.5: the data do not pin it to better than ±50 %; for a linear parameter
relative to max(|value|, scale)). The worst such parameter is held at the start soil's value and
the fit repeated, until every free parameter is identified. Held parameters are reported with
the reason. The correlation bound is 0.999 rather than 0.99 because ln kφ and n correlate at
≈ 0.996 even in a good test series (the sinkages span a factor of two at most, so ln z varies
little) while both are still recovered within about one standard error (docs/terramechanics.md);
holding one of them at a wrong start value would bias the other.

References:
    G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for Steering
    Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3), 233–250,
    2007 ("Ishigami 2007").
    J. Y. Wong, *Theory of Ground Vehicles*, 4th ed., Wiley, 2008, ch. 2 (the pressure–sinkage
    and shear parameters and how they are measured).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from roverpath.errors import InputError
from roverpath.rover import STANDARD_GRAVITY_M_S2

from . import fast
from .contact import ContactModel
from .soil import BekkerPressureSinkage, SoilParams
from .wheel import WheelParams

FloatArray = npt.NDArray[np.float64]

#: CSV columns every row needs.
REQUIRED_COLUMNS = ("slip", "load_n", "drawbar_pull_n")
#: CSV columns used when present (an empty cell: not measured in that row).
OPTIONAL_COLUMNS = ("slip_angle_deg", "sinkage_m", "torque_nm", "side_force_n")
#: The measured channels the model predicts, with their units.
CHANNELS: dict[str, str] = {
    "drawbar_pull_n": "N",
    "torque_nm": "N·m",
    "side_force_n": "N",
    "sinkage_m": "m",
}
#: |drawbar pull| and |side force| may not exceed this multiple of the load. A rigid wheel's
#: pull is bounded by the soil's shear strength, (c A + W tan φ), and tan φ ≤ tan 60° ≈ 1.73
#: for the friction angles SoilParams admits; 2 leaves room for cohesion. A larger ratio is
#: a units mistake (kgf for N, a tare not removed), not soil.
MAX_FORCE_TO_LOAD = 2.0
#: Singular values below this fraction of the largest make the Jacobian rank deficient.
RANK_RCOND = 1e-8
#: Bisection steps for the sinkage (r / 2⁵⁰ ≈ 1e-16 m).
_BISECTION_STEPS = 50


@dataclass(frozen=True)
class FitParameter:
    """One fittable soil parameter: its name (a SoilParams field, or the Bekker moduli), unit,
    scaling (``log``: u = ln value; ``linear``: u = value / scale) and bounds."""

    name: str
    unit: str
    scaling: Literal["log", "linear"]
    lower: float
    upper: float
    scale: float = 1.0

    def get(self, soil: SoilParams) -> float:
        ps = soil.pressure_sinkage
        if self.name in ("kc_n_per_m_np1", "kphi_n_per_m_np2"):
            assert isinstance(ps, BekkerPressureSinkage)
            return float(getattr(ps, self.name))
        return float(getattr(soil, self.name))

    def set(self, soil: SoilParams, value: float) -> SoilParams:
        ps = soil.pressure_sinkage
        changes: dict[str, Any] = {self.name: value}
        if self.name in ("kc_n_per_m_np1", "kphi_n_per_m_np2"):
            assert isinstance(ps, BekkerPressureSinkage)
            return replace(soil, pressure_sinkage=replace(ps, **changes))
        return replace(soil, **changes)

    def to_u(self, value: float) -> float:
        return math.log(value) if self.scaling == "log" else value / self.scale

    def from_u(self, u: float) -> float:
        return math.exp(u) if self.scaling == "log" else u * self.scale

    def u_bounds(self) -> tuple[float, float]:
        return self.to_u(self.lower), self.to_u(self.upper)


#: Everything :func:`fit_soil` can fit, with its bounds.
FIT_PARAMETERS: dict[str, FitParameter] = {
    p.name: p
    for p in (
        FitParameter("kc_n_per_m_np1", "N/m^(n+1)", "log", 1.0, 1e7),
        FitParameter("kphi_n_per_m_np2", "N/m^(n+2)", "log", 1e3, 1e9),
        FitParameter("sinkage_exponent_n", "-", "linear", 0.3, 2.0, 1.0),
        FitParameter("cohesion_pa", "Pa", "linear", 0.0, 20e3, 1e3),
        FitParameter("friction_angle_deg", "deg", "linear", 5.0, 55.0, 10.0),
        FitParameter("shear_modulus_x_m", "m", "log", 1e-4, 0.5),
        FitParameter("shear_modulus_y_m", "m", "log", 1e-4, 0.5),
        FitParameter("rebound_ratio", "-", "linear", 0.0, 1.0, 1.0),
        FitParameter("theta_m_a0", "-", "linear", 0.02, 0.98, 1.0),
        FitParameter("theta_m_a1", "-", "linear", -0.5, 0.5, 1.0),
    )
}
#: The parameters fitted by default: all of :data:`FIT_PARAMETERS`.
DEFAULT_FREE = tuple(FIT_PARAMETERS)


@dataclass(frozen=True, eq=False)
class WheelTestData:
    """Single-wheel test rows; a NaN in an optional channel means "not measured in that row".

    ``side_force_n`` uses the model's convention: the force of the soil on the wheel along +y
    (left), so it opposes the slide and is negative for β > 0 (docs/terramechanics.md).
    """

    slip: FloatArray
    load_n: FloatArray
    slip_angle_rad: FloatArray
    drawbar_pull_n: FloatArray
    torque_nm: FloatArray
    side_force_n: FloatArray
    sinkage_m: FloatArray
    source: str = "data"

    @property
    def rows(self) -> int:
        return int(self.slip.shape[0])

    def channel(self, name: str) -> FloatArray:
        value: FloatArray = getattr(self, name)
        return value

    def measured_channels(self) -> list[str]:
        """The channels with at least one measured value, in :data:`CHANNELS` order."""
        return [c for c in CHANNELS if np.isfinite(self.channel(c)).any()]

    def subset(self, index: Sequence[int] | FloatArray) -> WheelTestData:
        idx = np.asarray(index, dtype=np.int64)
        return WheelTestData(
            **{
                k: np.asarray(getattr(self, k))[idx]
                for k in (
                    "slip",
                    "load_n",
                    "slip_angle_rad",
                    "drawbar_pull_n",
                    "torque_nm",
                    "side_force_n",
                    "sinkage_m",
                )
            },
            source=self.source,
        )


def wheel_test_data(
    slip: Sequence[float] | FloatArray,
    load_n: Sequence[float] | FloatArray,
    drawbar_pull_n: Sequence[float] | FloatArray,
    *,
    slip_angle_deg: Sequence[float] | FloatArray | None = None,
    torque_nm: Sequence[float] | FloatArray | None = None,
    side_force_n: Sequence[float] | FloatArray | None = None,
    sinkage_m: Sequence[float] | FloatArray | None = None,
    source: str = "data",
    allow_missing: bool = False,
) -> WheelTestData:
    """Validated :class:`WheelTestData` from columns (lists or arrays of one length).

    Raises:
        InputError: a NaN or infinity (unless ``allow_missing``: NaN then marks an optional
            value not measured), a load ≤ 0, |slip| > 1, |slip angle| > 90°, a negative
            sinkage, or |drawbar pull| or |side force| above :data:`MAX_FORCE_TO_LOAD` times
            the load; the message names the first bad row (1-based).
    """
    s = np.asarray(slip, dtype=np.float64)
    n = s.shape[0]

    def column(name: str, values: Any, required: bool) -> FloatArray:
        if values is None:
            return np.full(n, np.nan)
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (n,):
            raise InputError(f"column {name} has {arr.size} values where slip has {n}.")
        bad = ~np.isfinite(arr) if (required or not allow_missing) else np.isinf(arr)
        if bad.any():
            row = int(np.argmax(bad)) + 1
            raise InputError(f"row {row}: {name} must be a finite number, got {arr[row - 1]}.")
        return arr

    s = column("slip", s, True)
    w = column("load_n", load_n, True)
    dp = column("drawbar_pull_n", drawbar_pull_n, True)
    beta_deg = column("slip_angle_deg", slip_angle_deg, False)
    tq = column("torque_nm", torque_nm, False)
    fy = column("side_force_n", side_force_n, False)
    h = column("sinkage_m", sinkage_m, False)
    beta_deg = np.where(np.isnan(beta_deg), 0.0, beta_deg) if slip_angle_deg is None else beta_deg
    if np.isnan(beta_deg).any():
        row = int(np.argmax(np.isnan(beta_deg))) + 1
        raise InputError(f"row {row}: slip_angle_deg is empty; give 0 for a straight run.")

    return _checked(s, w, dp, beta_deg, tq, fy, h, source)


def _checked(
    s: FloatArray,
    w: FloatArray,
    dp: FloatArray,
    beta_deg: FloatArray,
    tq: FloatArray,
    fy: FloatArray,
    h: FloatArray,
    source: str,
) -> WheelTestData:
    def bad(mask: npt.NDArray[np.bool_], message: Callable[[int], str]) -> None:
        if mask.any():
            i = int(np.argmax(mask))
            raise InputError(f"row {i + 1}: {message(i)}")

    bad(w <= 0, lambda i: f"load_n must be a positive load in N, got {w[i]:g}.")
    bad(np.abs(s) > 1, lambda i: f"slip must lie in [-1, 1], got {s[i]:g}.")
    bad(
        np.abs(beta_deg) > 90,
        lambda i: f"slip_angle_deg must lie in [-90, 90], got {beta_deg[i]:g}.",
    )
    bad(
        np.abs(dp) > MAX_FORCE_TO_LOAD * w,
        lambda i: (
            f"drawbar_pull_n {dp[i]:g} N exceeds {MAX_FORCE_TO_LOAD:g} × the load "
            f"{w[i]:g} N, more than any soil's shear strength can give (a units or tare error?)."
        ),
    )
    with np.errstate(invalid="ignore"):
        bad(
            np.abs(fy) > MAX_FORCE_TO_LOAD * w,
            lambda i: (
                f"side_force_n {fy[i]:g} N exceeds {MAX_FORCE_TO_LOAD:g} × the load "
                f"{w[i]:g} N (a units or tare error?)."
            ),
        )
        bad(h < 0, lambda i: f"sinkage_m must be ≥ 0 (depth below the surface), got {h[i]:g}.")
    return WheelTestData(
        slip=s,
        load_n=w,
        slip_angle_rad=np.radians(beta_deg),
        drawbar_pull_n=dp,
        torque_nm=tq,
        side_force_n=fy,
        sinkage_m=h,
        source=source,
    )


def read_wheel_csv(path: str | Path) -> WheelTestData:
    """Rows of a CSV file with a header naming :data:`REQUIRED_COLUMNS` (and any of
    :data:`OPTIONAL_COLUMNS`; other columns are ignored). Empty optional cells are "not
    measured"; every other cell must be a finite number.

    Raises:
        InputError: the file is missing or unreadable, a required column is missing, a cell is
            not a number, or a value is non-physical (:func:`wheel_test_data`).
    """
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            header = [h.strip() for h in (reader.fieldnames or [])]
            rows = list(reader)
    except FileNotFoundError:
        raise InputError(f"wheel data file {str(p)!r} does not exist.") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read wheel data file {str(p)!r}: {exc}.") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise InputError(
            f"wheel data file {p.name!r} lacks the column(s) {', '.join(missing)}; a header row "
            f"needs {', '.join(REQUIRED_COLUMNS)} (optional: {', '.join(OPTIONAL_COLUMNS)})."
        )
    present = [c for c in OPTIONAL_COLUMNS if c in header]
    values: dict[str, list[float]] = {c: [] for c in (*REQUIRED_COLUMNS, *present)}
    for line, row in enumerate(rows, start=2):
        clean = {(k or "").strip(): (v or "").strip() for k, v in row.items() if k is not None}
        for c in values:
            cell = clean.get(c, "")
            if cell == "" and c in OPTIONAL_COLUMNS:
                values[c].append(math.nan)
                continue
            try:
                x = float(cell)
            except ValueError:
                raise InputError(
                    f"{p.name} line {line}: column {c} holds {cell!r}, not a number."
                ) from None
            if not math.isfinite(x):
                raise InputError(f"{p.name} line {line}: column {c} must be finite, got {cell!r}.")
            values[c].append(x)
    if not values["slip"]:
        raise InputError(f"wheel data file {p.name!r} has a header but no rows.")
    beta = values.get("slip_angle_deg")
    if beta is not None:
        beta = [0.0 if math.isnan(b) else b for b in beta]  # an empty cell: a straight run
    return wheel_test_data(
        values["slip"],
        values["load_n"],
        values["drawbar_pull_n"],
        slip_angle_deg=beta,
        torque_nm=values.get("torque_nm"),
        side_force_n=values.get("side_force_n"),
        sinkage_m=values.get("sinkage_m"),
        source=p.name,
        allow_missing=True,
    )


# --- the model -------------------------------------------------------------------------------
@dataclass(frozen=True)
class WheelPrediction:
    """Steady-state predictions for each row; ``carried`` is False where the load exceeds what
    the wheel carries before sinking to its axle (that row is evaluated at h = r)."""

    drawbar_pull_n: FloatArray
    torque_nm: FloatArray
    side_force_n: FloatArray
    sinkage_m: FloatArray
    carried: npt.NDArray[np.bool_]

    def channel(self, name: str) -> FloatArray:
        value: FloatArray = getattr(self, name)
        return value


def predict_wheel_tests(
    soil: SoilParams,
    wheel: WheelParams,
    data: WheelTestData,
    *,
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
    gauss_points: int = 16,
) -> WheelPrediction:
    """The steady-state wheel (Fz = load) of every row, with the compiled model of fast.py."""
    fm = fast.FastWheelModel(
        ContactModel(soil=soil, wheel=wheel, gravity_m_s2=gravity_m_s2), gauss_points=gauss_points
    )
    return _predict(fm, data)


def _predict(fm: fast.FastWheelModel, data: WheelTestData) -> WheelPrediction:
    r = fm.contact.wheel.wheel_radius_m
    s, beta, w = data.slip, data.slip_angle_rad, data.load_n
    fz_full = fast.wheel_forces(fm, np.full(data.rows, r), s, beta)[2]
    carried = fz_full >= w
    lo = np.zeros(data.rows)
    hi = np.full(data.rows, r)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        fz = fast.wheel_forces(fm, mid, s, beta)[2]
        below = fz < w
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    h = np.where(carried, 0.5 * (lo + hi), r)
    fx, fy, _, tq = fast.wheel_forces(fm, h, s, beta)
    return WheelPrediction(fx, tq, fy, h, carried)


# --- the fit ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterEstimate:
    """One parameter after the fit: ``std_error`` is None for a held parameter."""

    name: str
    unit: str
    value: float
    start: float
    std_error: float | None
    held: str | None = None

    @property
    def relative_se(self) -> float | None:
        if self.std_error is None:
            return None
        return self.std_error / abs(self.value) if self.value else math.inf

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "unit": self.unit,
            "value": self.value,
            "start": self.start,
            "std_error": self.std_error,
            "held": self.held,
        }


@dataclass(frozen=True)
class ChannelResidual:
    """Residual of one channel: RMS and noise level σ used, in the channel's unit."""

    channel: str
    unit: str
    rows: int
    rms: float
    sigma: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "channel": self.channel,
            "unit": self.unit,
            "rows": self.rows,
            "rms": self.rms,
            "sigma": self.sigma,
        }


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """What :func:`fit_soil` found: the fitted soil, each parameter, each channel's residual.

    ``correlation`` is the correlation matrix of the free parameters (order of ``free``),
    ``singular_values`` those of the weighted Jacobian in the scaled space, ``held`` maps each
    parameter the data could not identify to the reason.
    """

    soil: SoilParams
    start_soil: SoilParams
    wheel: WheelParams
    gravity_m_s2: float
    estimates: tuple[ParameterEstimate, ...]
    residuals: tuple[ChannelResidual, ...]
    free: tuple[str, ...]
    held: dict[str, str]
    correlation: FloatArray
    singular_values: FloatArray
    rows: int
    residual_variance: float
    success: bool
    message: str
    evaluations: int
    data_source: str = "data"
    history: list[str] = field(default_factory=list)

    def estimate(self, name: str) -> ParameterEstimate:
        for e in self.estimates:
            if e.name == name:
                return e
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "soil": self.soil.to_dict(),
            "start_soil": self.start_soil.name,
            "wheel": self.wheel.to_dict(),
            "gravity_m_s2": self.gravity_m_s2,
            "rows": self.rows,
            "parameters": [e.to_dict() for e in self.estimates],
            "residuals": [r.to_dict() for r in self.residuals],
            "free": list(self.free),
            "held": dict(self.held),
            "correlation": np.round(self.correlation, 6).tolist(),
            "singular_values": self.singular_values.tolist(),
            "residual_variance": self.residual_variance,
            "success": self.success,
            "message": self.message,
            "evaluations": self.evaluations,
        }


@dataclass
class _Problem:
    data: WheelTestData
    wheel: WheelParams
    gravity_m_s2: float
    start: SoilParams
    free: list[FitParameter]
    sigma: dict[str, float]
    channels: list[str]
    evaluations: int = 0

    def soil_at(self, u: FloatArray) -> SoilParams:
        soil = self.start
        for p, x in zip(self.free, u, strict=True):
            lo, hi = p.lower, p.upper
            soil = p.set(soil, min(max(p.from_u(float(x)), lo), hi))
        return soil

    def prediction(self, u: FloatArray) -> WheelPrediction:
        self.evaluations += 1
        return predict_wheel_tests(
            self.soil_at(u), self.wheel, self.data, gravity_m_s2=self.gravity_m_s2
        )

    def residuals(self, u: FloatArray) -> FloatArray:
        pred = self.prediction(u)
        parts = []
        for c in self.channels:
            meas = self.data.channel(c)
            ok = np.isfinite(meas)
            parts.append((pred.channel(c)[ok] - meas[ok]) / self.sigma[c])
        return np.concatenate(parts)


def _channel_scale(data: WheelTestData, c: str) -> float:
    meas = data.channel(c)
    vals = meas[np.isfinite(meas)]
    rms = float(np.sqrt(np.mean(vals**2))) if vals.size else 0.0
    return rms if rms > 0 else 1.0


def _analyse(
    jac: FloatArray, res: FloatArray, free: list[FitParameter], u: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, float, FloatArray]:
    """(SE in u, correlation, singular values, s², weakest right singular vector)."""
    m, p = jac.shape
    s2 = float(res @ res) / max(m - p, 1)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    smax = sv[0] if sv.size else 0.0
    keep = sv > RANK_RCOND * smax
    inv = np.where(keep, 1.0 / np.where(keep, sv, 1.0) ** 2, np.inf)
    with np.errstate(invalid="ignore"):
        cov = (vt.T * np.where(np.isfinite(inv), inv, 0.0)) @ vt * s2
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # directions the data do not see: infinite variance for every parameter they involve
    for k in np.nonzero(~keep)[0]:
        se = np.where(np.abs(vt[k]) > 1e-6, np.inf, se)
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
        corr = np.where(denom > 0, cov / np.where(denom > 0, denom, 1.0), 0.0)
    np.fill_diagonal(corr, 1.0)
    weakest = vt[-1] if sv.size else np.zeros(p)
    if keep.all():
        weakest = np.zeros(p)
    return se, corr, sv, s2, weakest


def _relative_se(p: FitParameter, value: float, se_u: float) -> float:
    if p.scaling == "log":
        return se_u
    return se_u * p.scale / max(abs(value), p.scale)


def fit_soil(
    data: WheelTestData,
    wheel: WheelParams,
    start_soil: SoilParams,
    *,
    free: Sequence[str] = DEFAULT_FREE,
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
    noise: Mapping[str, float] | None = None,
    max_relative_se: float = 0.5,
    max_correlation: float = 0.999,
    name: str | None = None,
    max_evaluations: int = 400,
) -> CalibrationResult:
    """Fit the ``free`` parameters of ``start_soil`` to single-wheel test data (module doc).

    Args:
        data: the rows (:func:`read_wheel_csv` or :func:`wheel_test_data`).
        wheel: the tested wheel's radius and width.
        start_soil: the start point and the value of every parameter not fitted or held; must
            use the Bekker pressure–sinkage law.
        free: names from :data:`FIT_PARAMETERS`.
        gravity_m_s2: gravity of the test bed (the soil's unit weight γ = ρ g).
        noise: σ per channel in the channel's unit; channels not given are estimated.
        max_relative_se, max_correlation: the identifiability thresholds.
        name: the fitted soil's name (default ``<start>-calibrated``).
        max_evaluations: model evaluations per least-squares run.

    Raises:
        InputError: an unknown parameter, a Reece start soil, fewer rows than free parameters
            + 1, a sinkage at or beyond the wheel radius, or a bad noise level.
    """
    if not isinstance(start_soil.pressure_sinkage, BekkerPressureSinkage):
        raise InputError(
            "calibration fits Bekker moduli kc, kφ; start from a soil with the Bekker "
            "pressure–sinkage law."
        )
    unknown = [f for f in free if f not in FIT_PARAMETERS]
    if unknown:
        raise InputError(
            f"unknown parameter(s) {', '.join(unknown)} to fit; known: {', '.join(FIT_PARAMETERS)}."
        )
    if len(set(free)) != len(free) or not free:
        raise InputError("name each parameter to fit once, and at least one.")
    if data.rows < len(free) + 1:
        raise InputError(
            f"{data.rows} rows cannot fit {len(free)} parameters: give at least "
            f"{len(free) + 1} rows (free parameters + 1) or fit fewer parameters."
        )
    r = wheel.wheel_radius_m
    h = data.sinkage_m
    with np.errstate(invalid="ignore"):
        deep = h >= r
    if deep.any():
        i = int(np.argmax(deep))
        raise InputError(
            f"row {i + 1}: sinkage_m {h[i]:g} reaches the wheel radius {r:g} m; the model "
            "holds only below the axle (is the sinkage in metres?)."
        )
    channels = data.measured_channels()
    sigma: dict[str, float] = {}
    fixed_noise = dict(noise or {})
    for c, v in fixed_noise.items():
        if c not in CHANNELS:
            raise InputError(f"noise for unknown channel {c!r}; channels: {', '.join(CHANNELS)}.")
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"the noise level of {c} must be a positive number, got {v!r}.")
    for c in channels:
        sigma[c] = fixed_noise.get(c, _channel_scale(data, c))

    params = [FIT_PARAMETERS[f] for f in free]
    start_values = {p.name: p.get(start_soil) for p in FIT_PARAMETERS.values()}
    u_start = {p.name: p.to_u(min(max(start_values[p.name], p.lower), p.upper)) for p in params}
    for p in params:
        lo, hi = p.u_bounds()
        span = hi - lo
        u_start[p.name] = min(max(u_start[p.name], lo + 1e-6 * span), hi - 1e-6 * span)

    held: dict[str, str] = {}
    history: list[str] = []
    problem = _Problem(data, wheel, gravity_m_s2, start_soil, list(params), sigma, channels)
    u_current = dict(u_start)
    while True:
        active = problem.free
        x0 = np.array([u_current[p.name] for p in active])
        bounds = (
            np.array([p.u_bounds()[0] for p in active]),
            np.array([p.u_bounds()[1] for p in active]),
        )
        sol = least_squares(
            problem.residuals,
            x0,
            bounds=bounds,
            method="trf",
            x_scale=1.0,
            diff_step=1e-6,
            max_nfev=max_evaluations,
        )
        m = sol.fun.shape[0]
        if any(c not in fixed_noise for c in channels):
            pred = problem.prediction(sol.x)
            dof = math.sqrt(m / max(m - len(active), 1))
            for c in channels:
                if c in fixed_noise:
                    continue
                meas = data.channel(c)
                ok = np.isfinite(meas)
                rms = float(np.sqrt(np.mean((pred.channel(c)[ok] - meas[ok]) ** 2)))
                sigma[c] = max(rms * dof, 1e-9 * _channel_scale(data, c))
            sol = least_squares(
                problem.residuals,
                sol.x,
                bounds=bounds,
                method="trf",
                x_scale=1.0,
                diff_step=1e-6,
                max_nfev=max_evaluations,
            )
        se_u, corr, sv, s2, weakest = _analyse(sol.jac, sol.fun, active, sol.x)
        for p, x in zip(active, sol.x, strict=True):
            u_current[p.name] = float(x)
        values = [p.from_u(float(x)) for p, x in zip(active, sol.x, strict=True)]
        rse = np.array(
            [_relative_se(p, v, float(e)) for p, v, e in zip(active, values, se_u, strict=True)]
        )
        worst: tuple[int, str] | None = None
        if np.any(weakest):
            colnorm = np.linalg.norm(sol.jac, axis=0)
            dead = colnorm <= RANK_RCOND * max(float(colnorm.max()), 1e-300)
            if dead.any():
                k = int(np.argmax(dead))
                worst = (k, "no prediction depends on it for these rows (zero Jacobian column)")
            else:
                k = int(np.argmax(np.abs(weakest)))
                partners = [
                    active[j].name
                    for j in np.argsort(-np.abs(weakest))
                    if j != k and abs(weakest[j]) > 1e-3
                ]
                worst = (
                    k,
                    (
                        "the data fix only its combination with " + ", ".join(partners)
                        if partners
                        else "the data do not constrain it"
                    )
                    + " (rank-deficient Jacobian)",
                )
        else:
            pairs = [
                (i, j)
                for i in range(len(active))
                for j in range(i + 1, len(active))
                if abs(corr[i, j]) > max_correlation
            ]
            if pairs:
                i, j = max(pairs, key=lambda ij: abs(corr[ij]))
                k = i if rse[i] >= rse[j] else j
                other = active[j if k == i else i].name
                worst = (
                    k,
                    f"correlation {corr[i, j]:+.4f} with {other} (above ±{max_correlation:g})",
                )
            elif len(active) and float(np.max(rse)) > max_relative_se:
                k = int(np.argmax(rse))
                worst = (
                    k,
                    f"relative standard error {rse[k]:.3g} above {max_relative_se:g}",
                )
        if worst is None or len(active) == 1:
            if worst is not None:
                k, why = worst
                history.append(f"{active[k].name}: {why} (the only free parameter; kept)")
            break
        k, why = worst
        name_k = active[k].name
        held[name_k] = why
        history.append(f"held {name_k}: {why}")
        problem.free = [p for p in active if p.name != name_k]

    active = problem.free
    fitted = problem.soil_at(sol.x)
    pred = predict_wheel_tests(fitted, wheel, data, gravity_m_s2=gravity_m_s2)
    residuals = []
    for c in channels:
        meas = data.channel(c)
        ok = np.isfinite(meas)
        rms = float(np.sqrt(np.mean((pred.channel(c)[ok] - meas[ok]) ** 2)))
        residuals.append(ChannelResidual(c, CHANNELS[c], int(ok.sum()), rms, sigma[c]))
    estimates = []
    se_of = {p.name: float(e) for p, e in zip(active, se_u, strict=True)}
    for p in params:
        value = p.get(fitted)
        if p.name in se_of:
            e_u = se_of[p.name]
            se = value * e_u if p.scaling == "log" else p.scale * e_u
            estimates.append(ParameterEstimate(p.name, p.unit, value, start_values[p.name], se))
        else:
            estimates.append(
                ParameterEstimate(
                    p.name, p.unit, value, start_values[p.name], None, held=held[p.name]
                )
            )
    soil_name = name or f"{start_soil.name}-calibrated"
    fitted = replace(
        fitted,
        name=soil_name,
        source=_source_text(data, start_soil, estimates, residuals, held),
    )
    return CalibrationResult(
        soil=fitted,
        start_soil=start_soil,
        wheel=wheel,
        gravity_m_s2=gravity_m_s2,
        estimates=tuple(estimates),
        residuals=tuple(residuals),
        free=tuple(p.name for p in active),
        held=held,
        correlation=corr,
        singular_values=sv,
        rows=data.rows,
        residual_variance=s2,
        success=bool(sol.success),
        message=str(sol.message),
        evaluations=problem.evaluations,
        data_source=data.source,
        history=history,
    )


def _source_text(
    data: WheelTestData,
    start: SoilParams,
    estimates: Sequence[ParameterEstimate],
    residuals: Sequence[ChannelResidual],
    held: Mapping[str, str],
) -> str:
    fitted = ", ".join(
        f"{e.name} = {e.value:.5g} ± {e.std_error:.2g}"
        for e in estimates
        if e.std_error is not None
    )
    res = ", ".join(f"{r.channel} {r.rms:.3g} {r.unit}" for r in residuals)
    text = (
        f"roverpath calibrate: bounded least-squares fit of the Ishigami 2007 steady-state "
        f"wheel to {data.source} ({data.rows} rows), starting from {start.name}. Fitted "
        f"(± 1 standard error): {fitted}. RMS residuals: {res}."
    )
    if held:
        text += (
            f" Held at {start.name}'s values (not identified by the data): "
            + "; ".join(f"{k} ({v})" for k, v in held.items())
            + "."
        )
    text += " Other fields: the start soil's."
    return text[:4000]
