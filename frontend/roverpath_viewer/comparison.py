"""The comparison of the candidates: colours, legend, the table and the time-series charts.

The table is the paper's Table 2 (the dynamic mobility index of each run: max roll, max pitch,
max slip ratio, max slip angle, elapsed time, energy) with the outcome, path length and mean
power, and the weight ranges of its Table 1 (W_L, W_roll, W_pitch of each candidate); driven
operator paths (``GET /plans/{id}/paths``) follow the candidates with the same columns. The
charts are its Figs. 7 (roll and pitch against time) and 8 (power against time).

Past the paper (docs/uncertainty.md, docs/comparison.md): a second, transposed table with a
column per path (operator paths too, from the result's ``operator_paths``) and the rows
"Pareto-optimal" and, when the plan ran the Monte Carlo, "P(reach goal)" (with Wilson's 95 %
interval), "P(least energy)", "energy p50 Wh" and "energy p90 Wh"; the risk-aware
recommendation and the deterministic recommendation's stability beside the deterministic one;
a box per candidate of its energy over the soil samples; the Pareto scatter (energy against
max tilt); and, when the plan ran a sensitivity analysis, a bar chart of each parameter's
total- and first-order Sobol' index (or Morris μ* and σ) for the energy gap between the two
best candidates.

Everything here reads the plan result of ``GET /api/v1/plans/{id}`` as the API sends it; a
candidate without a ``simulation`` block, or whose status is ``not-simulated``, shows
"not simulated" in the simulation columns.
"""

from __future__ import annotations

import math
from typing import Any

import plotly.graph_objects as go
from plotly.subplots import make_subplots

# Saturated, far from the earthy terrain ramps, so each path stays findable on a screenshot.
CANDIDATE_RGB: tuple[tuple[int, int, int], ...] = (
    (230, 25, 75),  # red
    (0, 110, 230),  # blue
    (20, 200, 60),  # green
    (255, 140, 0),  # orange
    (170, 40, 220),  # purple
    (0, 220, 230),  # cyan
    (255, 40, 220),  # magenta
    (250, 230, 0),  # yellow
)

# operator paths: drawn white and dashed on the terrain, dashed grey in the charts
OPERATOR_RGB = (250, 250, 250)
OPERATOR_CHART_RGB = (90, 90, 90)
OPERATOR_DASHES = ("dash", "dot", "dashdot", "longdash")

NOT_SIMULATED = "not simulated"
ATTITUDE_HEIGHT_PX = 380
POWER_HEIGHT_PX = 250
ENERGY_HEIGHT_PX = 300
PARETO_HEIGHT_PX = 340
SENSITIVITY_HEIGHT_PX = 320
SIMULATED_OUTCOMES = ("reached", "stuck", "rollover", "deviated", "timeout")

# (heading, key in simulation, decimals): the paper's Table 2 plus mean power
SIM_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("max roll °", "max_roll_deg", 2),
    ("max pitch °", "max_pitch_deg", 2),
    ("max slip ratio", "max_slip_ratio", 3),
    ("max slip angle °", "max_slip_angle_deg", 2),
    ("time s", "elapsed_s", 1),
    ("energy Wh", "energy_wh", 3),
    ("mean power W", "mean_power_w", 2),
)


def colour_of(index: int) -> tuple[int, int, int]:
    return CANDIDATE_RGB[index % len(CANDIDATE_RGB)]


def hex_of(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def simulation_of(candidate: dict[str, Any]) -> dict[str, Any] | None:
    """The candidate's simulation block when it was driven (an outcome), else None."""
    sim = candidate.get("simulation")
    if not isinstance(sim, dict) or sim.get("status") not in SIMULATED_OUTCOMES:
        return None
    return sim


def _is_not_simulated(status: str | None) -> bool:
    return status is None or status.replace("_", "-") == "not-simulated"


def outcome_of(candidate: dict[str, Any], progress_status: str | None = None) -> str:
    """The run's outcome, the candidate's job status while it has none, or "not simulated"."""
    sim = candidate.get("simulation")
    status = str(sim["status"]) if isinstance(sim, dict) and sim.get("status") else None
    if status is None:
        status = progress_status
    return NOT_SIMULATED if _is_not_simulated(status) else str(status)


def recommended_label(result: dict[str, Any]) -> str | None:
    """``recommended`` (a label), or ``recommendation.label`` where the API nests it."""
    label = result.get("recommended")
    if label is None and isinstance(result.get("recommendation"), dict):
        label = result["recommendation"].get("label")
    return str(label) if label else None


def _fmt(value: Any, decimals: int) -> str:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return "–"
    return f"{value:.{decimals}f}"


def _range(weights: dict[str, Any], name: str) -> str:
    lo, hi = weights.get(f"{name}_min"), weights.get(f"{name}_max")
    if lo is None and hi is None:
        value = weights.get(name)
        return _fmt(value, 2)
    if lo == hi:
        return _fmt(lo, 2)
    return f"{_fmt(lo, 2)}–{_fmt(hi, 2)}"


def is_operator(label: str) -> bool:
    return label.startswith("op-")


def operator_row(path: dict[str, Any]) -> dict[str, str]:
    """A driven (or queued, or failed) operator path with the candidates' columns."""
    sim = simulation_of(path)
    row = {
        "path": str(path.get("id") or path.get("label")),
        "W_L": "operator",
        "W_roll": "–",
        "W_pitch": "–",
        "length m": _fmt(path.get("length_m"), 2),
        "outcome": str(sim["status"]) if sim else str(path.get("status", "?")),
    }
    for heading, key, decimals in SIM_COLUMNS:
        row[heading] = _fmt(sim.get(key), decimals) if sim else "–"
    return row


def table_rows(
    result: dict[str, Any],
    progress: dict[str, str] | None = None,
    operator_paths: list[dict[str, Any]] | None = None,
) -> list[dict[str, str]]:
    """One row per candidate, then one per operator path: every cell as the table shows it."""
    rows = []
    recommended = recommended_label(result)
    for candidate in result.get("candidates", []):
        label = str(candidate["label"])
        weights = candidate.get("weights", {})
        sim = simulation_of(candidate)
        row = {
            "path": f"{label} ★" if label == recommended else label,
            "W_L": _range(weights, "w_l"),
            "W_roll": _range(weights, "w_roll"),
            "W_pitch": _range(weights, "w_pitch"),
            "length m": _fmt(candidate.get("length_m"), 2),
            "outcome": outcome_of(candidate, (progress or {}).get(label)),
        }
        for heading, key, decimals in SIM_COLUMNS:
            row[heading] = _fmt(sim.get(key), decimals) if sim else "–"
        rows.append(row)
    rows += [operator_row(p) for p in operator_paths or []]
    return rows


def table_markdown(
    result: dict[str, Any],
    progress: dict[str, str] | None = None,
    operator_paths: list[dict[str, Any]] | None = None,
) -> str:
    rows = table_rows(result, progress, operator_paths)
    if not rows:
        return "_No candidate path: the planner found no way from the start to the goal._"
    headings = list(rows[0])
    lines = [
        "| " + " | ".join(headings) + " |",
        "|" + "|".join(":---" if h == "path" else "---:" for h in headings) + "|",
    ]
    lines += ["| " + " | ".join(row[h] for h in headings) + " |" for row in rows]
    return "\n".join(lines)


def recommendation_markdown(result: dict[str, Any]) -> str:
    """The recommendation and why (the evaluation's own sentence where it gives one)."""
    candidates = result.get("candidates", [])
    simulated = [c for c in candidates if simulation_of(c)]
    label = recommended_label(result)
    reason = result.get("recommendation")
    if isinstance(reason, dict):
        reason = reason.get("reason") or reason.get("explanation")
    if label:
        head = f"**Recommended: path {label}** ★"
        return (f"{head}  \n{reason}" if reason else head) + risk_aware_markdown(result)
    if not candidates:
        return "**No recommendation**: there is no candidate path."
    if not simulated:
        return (
            "**No recommendation yet — not simulated**: the candidates were planned but not "
            "driven, so there is no energy to compare; the table shows their planning "
            "figures." + (f"  \nThe API says: {reason}" if reason else "")
        )
    return f"**No recommendation**  \n{reason or 'no run reached the goal.'}" + (
        risk_aware_markdown(result)
    )


def risk_aware_markdown(result: dict[str, Any]) -> str:
    """The risk-aware verdict of the soil Monte Carlo, as a paragraph to append ('' without)."""
    block = result.get("uncertainty")
    if not isinstance(block, dict):
        return ""
    label = block.get("recommended")
    samples = block.get("samples")
    head = (
        f"**Risk-aware ({samples} soil samples): path {label}**"
        if label
        else f"**Risk-aware ({samples} soil samples): no path is reliable enough**"
    )
    sentence = block.get("recommendation") or ""
    out = f"\n\n{head}  \n{sentence}"
    if "recommendation_stability" in block:
        stability = block.get("recommendation_stability")
        why = block.get("recommendation_stability_explanation") or ""
        value = _fmt(stability, 2) if stability is not None else "none"
        out += f"  \n**Recommendation stability: {value}** ({why})"
    return out


def uncertainty_of(candidate: dict[str, Any]) -> dict[str, Any] | None:
    block = candidate.get("uncertainty")
    return block if isinstance(block, dict) and block.get("samples") else None


def _pareto_cell(result: dict[str, Any], label: str) -> str:
    pareto = result.get("pareto")
    if not isinstance(pareto, dict):
        return "–"
    if label in (pareto.get("front") or []):
        return "yes"
    dominated = (pareto.get("dominated_by") or {}).get(label)
    if dominated:
        return "no (by " + ", ".join(str(d) for d in dominated) + ")"
    if label in (pareto.get("not_eligible") or {}):
        return "not eligible"
    return "–"


def _stat(block: dict[str, Any] | None, key: str, decimals: int) -> str:
    energy = (block or {}).get("energy_wh")
    return _fmt(energy.get(key), decimals) if isinstance(energy, dict) else "–"


def _merged_operator_paths(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The operator paths the API merged into the result (label → entry): their Pareto
    standing and, with uncertainty, their block over the plan's draws."""
    return {
        str(p.get("label")): p
        for p in result.get("operator_paths") or []
        if isinstance(p, dict) and p.get("label")
    }


def risk_rows(
    result: dict[str, Any], operator_paths: list[dict[str, Any]] | None = None
) -> dict[str, dict[str, str]]:
    """The transposed table: row name → {path label → cell}. Rows: "Pareto-optimal" always;
    "P(reach goal)", "P(least energy)", "energy p50 Wh", "energy p90 Wh" when the plan
    sampled the draws. Operator paths take their cells from the result's ``operator_paths``
    (the API merges the driven ones in); one the result does not hold yet reads "–"."""
    candidates = result.get("candidates", [])
    labels = [str(c["label"]) for c in candidates]
    ops = [str(p.get("id") or p.get("label")) for p in operator_paths or []]
    merged = _merged_operator_paths(result)
    rows: dict[str, dict[str, str]] = {
        "Pareto-optimal": {lb: _pareto_cell(result, lb) for lb in labels}
        | {
            op: (_pareto_cell(result, op) + " (operator)" if op in merged else "– (operator)")
            for op in ops
        }
    }
    blocks = {str(c["label"]): uncertainty_of(c) for c in candidates}
    blocks |= {op: uncertainty_of(merged[op]) if op in merged else None for op in ops}
    if any(blocks.values()):
        reach, least, p50, p90 = {}, {}, {}, {}
        for lb in [*labels, *ops]:
            b = blocks[lb]
            if b is None:
                reach[lb] = least[lb] = p50[lb] = p90[lb] = "–"
                continue
            lo, hi = (b.get("success_probability_95") or [None, None])[:2]
            reach[lb] = (
                f"{_fmt(b.get('success_probability'), 2)} ({_fmt(lo, 2)}–{_fmt(hi, 2)}) "
                f"{b.get('reached')}/{b.get('samples')}"
            )
            least[lb] = (
                f"{_fmt(b.get('p_least_energy'), 2)} {b.get('least_energy_draws')}/"
                f"{b.get('samples')}"
                if b.get("p_least_energy") is not None
                else "–"
            )
            p50[lb], p90[lb] = _stat(b, "p50", 3), _stat(b, "p90", 3)
        rows["P(reach goal)"] = reach
        if any(b is not None and "p_least_energy" in b for b in blocks.values()):
            rows["P(least energy)"] = least  # results stored before it was computed lack it
        rows["energy p50 Wh"] = p50
        rows["energy p90 Wh"] = p90
    return rows


def risk_table_markdown(
    result: dict[str, Any], operator_paths: list[dict[str, Any]] | None = None
) -> str:
    rows = risk_rows(result, operator_paths)
    labels = list(next(iter(rows.values())))
    if not labels:
        return ""
    lines = [
        "| | " + " | ".join(labels) + " |",
        "|:---|" + "|".join("---:" for _ in labels) + "|",
    ]
    lines += [
        f"| {name} | " + " | ".join(cells[lb] for lb in labels) + " |"
        for name, cells in rows.items()
    ]
    return "\n".join(lines)


def legend_html(result: dict[str, Any], operator_paths: list[dict[str, Any]] | None = None) -> str:
    """Each candidate's label in its path colour (HTML spans inside the markdown), then each
    operator path (dashed white on the terrain)."""
    recommended = recommended_label(result)
    parts = []
    for i, candidate in enumerate(result.get("candidates", [])):
        label = str(candidate["label"])
        colour = hex_of(colour_of(i))
        star = " ★ recommended" if label == recommended else ""
        parts.append(
            f'<span style="color:{colour};font-weight:700">━━ {label}</span>'
            f" {_fmt(candidate.get('length_m'), 2)} m{star}"
        )
    for path in operator_paths or []:
        label = str(path.get("id") or path.get("label"))
        name = f" “{path['name']}”" if path.get("name") else ""
        parts.append(
            f'<span style="color:#444;font-weight:700">╌╌ {label}</span>{name} '
            f"{_fmt(path.get('length_m'), 2)} m, operator path ({path.get('status', '?')})"
        )
    return "<br/>".join(parts) if parts else "_no candidates_"


def line_style(label: str, index: int) -> dict[str, Any]:
    """The plotly line of a candidate (its path colour) or an operator path (grey, dashed)."""
    if is_operator(label):
        dash = OPERATOR_DASHES[index % len(OPERATOR_DASHES)]
        return {"color": hex_of(OPERATOR_CHART_RGB), "width": 1.5, "dash": dash}
    return {"color": hex_of(colour_of(index)), "width": 1.5}


def charts(
    trajectories: dict[str, dict[str, list[Any]]],
    labels: list[str],
    operator_labels: list[str] | None = None,
) -> tuple[go.Figure, go.Figure]:
    """Fig. 7 (roll and pitch against time) and Fig. 8 (total power against time); operator
    paths after the candidates, dashed."""
    attitude = make_subplots(
        rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08, subplot_titles=("roll", "pitch")
    )
    power = go.Figure()
    series = list(enumerate(labels)) + list(enumerate(operator_labels or []))
    for i, label in series:
        columns = trajectories.get(label)
        if not columns or "t_s" not in columns:
            continue
        t = columns["t_s"]
        line = line_style(label, i)
        for row, key in ((1, "roll_deg"), (2, "pitch_deg")):
            if key in columns:
                attitude.add_trace(
                    go.Scatter(
                        x=t,
                        y=columns[key],
                        name=label,
                        line=line,
                        showlegend=row == 1,
                        mode="lines",
                    ),
                    row=row,
                    col=1,
                )
        if "total_power_w" in columns:
            power.add_trace(
                go.Scatter(x=t, y=columns["total_power_w"], name=label, line=line, mode="lines")
            )
    margin = {"l": 40, "r": 10, "t": 30, "b": 35}
    attitude.update_layout(
        margin=margin, height=ATTITUDE_HEIGHT_PX, legend={"orientation": "h", "y": -0.2}
    )
    attitude.update_yaxes(title_text="deg")
    attitude.update_xaxes(title_text="time s", row=2, col=1)
    power.update_layout(
        margin=margin,
        height=POWER_HEIGHT_PX,
        title={"text": "power", "x": 0.5},
        xaxis_title="time s",
        yaxis_title="W",
        legend={"orientation": "h", "y": -0.3},
    )
    return attitude, power


def energy_figure(result: dict[str, Any]) -> go.Figure | None:
    """A box per sampled candidate: p10–p90 box, p50 line, min–max whiskers, mean dashed
    (the API gives the summary, not the samples). None when no candidate was sampled."""
    fig = go.Figure()
    for i, candidate in enumerate(result.get("candidates", [])):
        block = uncertainty_of(candidate)
        energy = (block or {}).get("energy_wh")
        if not isinstance(energy, dict) or energy.get("p50") is None:
            continue
        label = str(candidate["label"])
        colour = hex_of(colour_of(i))
        fig.add_trace(
            go.Box(
                name=label,
                x=[label],
                q1=[energy["p10"]],
                median=[energy["p50"]],
                q3=[energy["p90"]],
                lowerfence=[energy.get("min", energy["p10"])],
                upperfence=[energy.get("max", energy["p90"])],
                mean=[energy.get("mean", energy["p50"])],
                marker_color=colour,
                line_color=colour,
                boxpoints=False,
                hovertemplate=(
                    f"{label}: P(reach) {_fmt(block.get('success_probability'), 2)} "  # type: ignore[union-attr]
                    f"({block.get('reached')}/{block.get('samples')})<extra></extra>"  # type: ignore[union-attr]
                ),
            )
        )
    if not fig.data:
        return None
    fig.update_layout(
        margin={"l": 45, "r": 10, "t": 40, "b": 35},
        height=ENERGY_HEIGHT_PX,
        title={"text": "energy over the soil samples (box p10–p90, whiskers min–max)", "x": 0.5},
        yaxis_title="Wh (runs that reached the goal)",
        showlegend=False,
    )
    return fig


def gap_sensitivity(result: dict[str, Any]) -> dict[str, Any] | None:
    """The gap output of the result's ``sensitivity`` block when it has indices, else None."""
    block = result.get("sensitivity")
    if not isinstance(block, dict):
        return None
    for out in block.get("outputs") or []:
        if out.get("output") == "energy_gap_wh" and out.get("indices"):
            return dict(out)
    return None


def sensitivity_figure(result: dict[str, Any]) -> go.Figure | None:
    """Bars per parameter for the energy gap of the two best candidates, largest first: ST and
    S1 with their 95 % half-widths (Sobol'), or μ* (with its half-width) and σ (Morris). None
    without a sensitivity analysis that gave the gap indices."""
    gap = gap_sensitivity(result)
    if gap is None:
        return None
    names = list(gap["ranking"])
    idx = gap["indices"]
    sobol = gap.get("method") == "sobol"
    bars = (
        (
            ("ST", "ST_conf", "total order ST", "#1f3c88"),
            ("S1", "S1_conf", "first order S1", "#7fa7e6"),
        )
        if sobol
        else (
            ("mu_star", "mu_star_conf", "μ* (Wh)", "#1f3c88"),
            ("sigma", None, "σ (Wh)", "#7fa7e6"),
        )
    )
    fig = go.Figure()
    for key, conf, name, colour in bars:
        errors = [idx[n].get(conf) or 0.0 for n in names] if conf else None
        fig.add_trace(
            go.Bar(
                name=name,
                x=names,
                y=[idx[n].get(key) for n in names],
                marker_color=colour,
                error_y={"type": "data", "array": errors, "visible": True} if errors else None,
            )
        )
    deciding = ", ".join(gap.get("deciding") or []) or "none"
    fig.update_layout(
        barmode="group",
        margin={"l": 45, "r": 10, "t": 60, "b": 110},
        height=SENSITIVITY_HEIGHT_PX,
        title={
            "text": f"what decides {gap.get('second')} − {gap.get('best')} (energy gap): "
            f"{deciding}<br><sup>{gap.get('samples_used')} "
            f"{'blocks' if sobol else 'trajectories'} used, {gap.get('excluded_groups')} "
            f"excluded; ranking swapped in {gap.get('ranking_swaps')} runs</sup>",
            "x": 0.5,
        },
        yaxis_title="Sobol' index" if sobol else "Wh over the interval",
        xaxis_tickangle=-40,
        legend={"orientation": "h", "y": 1.02, "x": 1, "xanchor": "right", "yanchor": "bottom"},
    )
    return fig


def pareto_figure(result: dict[str, Any]) -> go.Figure | None:
    """Energy against max tilt (max of max roll and max pitch) of the runs in the Pareto view:
    the front in full colour with a black rim, dominated runs faded; operator paths (listed in
    ``pareto.operator_paths``) as grey diamonds; marker size grows with the elapsed time,
    hover gives time and slip. None when no run is eligible."""
    pareto = result.get("pareto")
    if not isinstance(pareto, dict) or not pareto.get("values"):
        return None
    front = set(pareto.get("front") or [])
    index = {str(c["label"]): i for i, c in enumerate(result.get("candidates", []))}
    values: dict[str, dict[str, float]] = pareto["values"]
    times = [float(v.get("elapsed_s", 0.0)) for v in values.values()]
    t_lo, t_hi = min(times), max(times)
    dominated_by = pareto.get("dominated_by") or {}
    operators = set(pareto.get("operator_paths") or [])
    fig = go.Figure()
    for on_front, name in ((True, "Pareto front"), (False, "dominated")):
        labels = [lb for lb in values if (lb in front) == on_front]
        if not labels:
            continue
        v = [values[lb] for lb in labels]
        sizes = [
            14 + 14 * ((x["elapsed_s"] - t_lo) / (t_hi - t_lo) if t_hi > t_lo else 0.5) for x in v
        ]
        colours = [
            hex_of(OPERATOR_CHART_RGB if lb in operators else colour_of(index.get(lb, 0)))
            for lb in labels
        ]
        symbols = ["diamond" if lb in operators else "circle" for lb in labels]
        dominators = [", ".join(dominated_by.get(lb) or []) or "none" for lb in labels]
        fig.add_trace(_pareto_trace(name, on_front, labels, v, sizes, colours, dominators, symbols))
    left_out = pareto.get("not_eligible") or {}
    note = "; ".join(f"{k}: {v}" for k, v in left_out.items())
    fig.update_layout(
        margin={"l": 45, "r": 10, "t": 40, "b": 60 if note else 35},
        height=PARETO_HEIGHT_PX,
        title={"text": "Pareto view: energy vs max tilt (size: time)", "x": 0.5},
        xaxis_title="energy Wh",
        yaxis_title="max tilt ° (max of roll, pitch)",
        legend={"orientation": "h", "y": -0.25},
    )
    if note:
        fig.add_annotation(
            text=f"not in the view: {note}",
            showarrow=False,
            xref="paper",
            yref="paper",
            x=0,
            y=-0.32,
            xanchor="left",
            font={"size": 10},
        )
    return fig


def _pareto_trace(
    name: str,
    on_front: bool,
    labels: list[str],
    values: list[dict[str, float]],
    sizes: list[float],
    colours: list[str],
    dominators: list[str],
    symbols: list[str] | None = None,
) -> go.Scatter:
    """One group of the Pareto view (the front, or the dominated runs, faded)."""
    return go.Scatter(
        name=name,
        x=[x["energy_wh"] for x in values],
        y=[x["max_tilt_deg"] for x in values],
        mode="markers+text",
        text=labels,
        textposition="top center",
        customdata=[
            [x["elapsed_s"], x["max_slip_ratio"], by]
            for x, by in zip(values, dominators, strict=True)
        ],
        hovertemplate=(
            "%{text}: %{x:.3f} Wh, tilt %{y:.2f}°<br>time %{customdata[0]:.1f} s, "
            "max slip %{customdata[1]:.3f}<br>dominated by %{customdata[2]}"
            "<extra></extra>"
        ),
        marker={
            "size": sizes,
            "color": colours,
            "symbol": symbols or "circle",
            "opacity": 1.0 if on_front else 0.3,
            "line": {"color": "#000000" if on_front else "#999999", "width": 2},
        },
    )
