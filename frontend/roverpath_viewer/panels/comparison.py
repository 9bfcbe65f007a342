"""The panel docked on the right, tab "Comparison": the recommendation, the table of the
candidates and operator paths, the risk table, and the energy, Pareto, attitude and power
charts (the pure parts are :mod:`roverpath_viewer.comparison`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import plotly.graph_objects as go
import viser

from roverpath_viewer import comparison as cmp
from roverpath_viewer.panels.terrain import NO_CANDIDATES_HTML
from roverpath_viewer.state import TabState

if TYPE_CHECKING:
    from roverpath_viewer.session import Session

COMPARISON_WIDTH_PX = 600
NO_PLAN_TEXT = "_Run or open a plan to compare its candidates._"
QUIET = {"displayModeBar": False}


class ComparisonPanel:
    def __init__(self, state: TabState, page: Session) -> None:
        self.state, self.page = state, page
        gui = state.client.gui
        panel = gui.add_panel()
        with panel.add_tab("Comparison", viser.Icon.TABLE):
            self.recommend_md = gui.add_markdown(NO_PLAN_TEXT)
            self.table_md = gui.add_markdown("")
            self.risk_md = gui.add_markdown("")
            self.energy_plot = self._plot(go.Figure(), cmp.ENERGY_HEIGHT_PX)
            self.pareto_plot = self._plot(go.Figure(), cmp.PARETO_HEIGHT_PX)
            self.sensitivity_plot = self._plot(go.Figure(), cmp.SENSITIVITY_HEIGHT_PX)
            attitude, power = cmp.charts({}, [])
            self.attitude_plot = self._plot(attitude, cmp.ATTITUDE_HEIGHT_PX)
            self.power_plot = self._plot(power, cmp.POWER_HEIGHT_PX)
            self.charts_md = gui.add_markdown("")
        panel.dock_right()
        panel.set_width(COMPARISON_WIDTH_PX)

    def _plot(self, figure: go.Figure, height_px: float) -> viser.GuiPlotlyHandle:
        # viser 1.1.1 sizes the plot as height = width × aspect (not width / height)
        return self.state.client.gui.add_plotly(
            figure, config=QUIET, aspect=height_px / COMPARISON_WIDTH_PX, visible=False
        )

    def clear(self) -> None:
        self.risk_md.content = ""
        self.energy_plot.visible = False
        self.pareto_plot.visible = False
        self.sensitivity_plot.visible = False
        self.recommend_md.content = NO_PLAN_TEXT
        self.table_md.content = ""
        self.attitude_plot.visible = False
        self.power_plot.visible = False
        self.charts_md.content = ""
        self.page.terrain_panel.legend.content = NO_CANDIDATES_HTML

    def show_result(self, result: dict[str, Any]) -> None:
        self.recommend_md.content = cmp.recommendation_markdown(result)

    def show_figures(self, result: dict[str, Any]) -> None:
        """The energy, Pareto and sensitivity charts, where the result has what they need."""
        energy = cmp.energy_figure(result)
        if energy is not None:
            self.energy_plot.figure = energy
            self.energy_plot.visible = True
        pareto = cmp.pareto_figure(result)
        if pareto is not None:
            self.pareto_plot.figure = pareto
            self.pareto_plot.visible = True
        sensitivity = cmp.sensitivity_figure(result)
        if sensitivity is not None:
            self.sensitivity_plot.figure = sensitivity
            self.sensitivity_plot.visible = True

    def say_not_simulated(self) -> None:
        self.charts_md.content = (
            "_Charts of roll, pitch and power appear once the candidates are simulated._"
        )

    def show_charts(self, labels: list[str], ops: list[str]) -> None:
        """Roll, pitch and power against time of every simulated run."""
        state = self.state
        missing = [lb for lb in labels if lb not in state.tracks]
        attitude, power = cmp.charts(state.series, labels, ops)
        self.attitude_plot.figure = attitude
        self.power_plot.figure = power
        self.attitude_plot.visible = True
        self.power_plot.visible = True
        self.charts_md.content = (
            "Roll and pitch (the paper's Fig. 7) and power (Fig. 8) against time"
            + ("; operator paths dashed" if ops else "")
            + "."
            + (f"  \nNot simulated: {', '.join(missing)}." if missing else "")
        )

    def show_tables(self) -> None:
        """The legend, the tables, and the paths offered for export and playback."""
        state = self.state
        if state.result is None or state.plan is None:
            return
        result, paths = state.result, state.operator_paths
        progress = (state.plan.get("progress") or {}).get("candidates") or {}
        self.page.terrain_panel.legend.content = cmp.legend_html(result, paths)
        self.table_md.content = cmp.table_markdown(result, progress, paths)
        self.risk_md.content = self._risk_text(result)
        labels = state.candidate_labels()
        driven = [str(p["id"]) for p in paths if cmp.simulation_of(p)]
        self.page.exports_panel.offer(
            [*labels, *driven] or ["(none)"], cmp.recommended_label(result)
        )
        self.page.playback_panel.offer_rovers(
            [*labels, *[lb for lb in driven if lb in state.tracks]], keep=True
        )

    def _risk_text(self, result: dict[str, Any]) -> str:
        risk = cmp.risk_table_markdown(result, self.state.operator_paths)
        if not risk:
            return ""
        monte_carlo = (
            "; soil Monte Carlo: P(reach goal) with Wilson's 95 % interval and "
            "reached/samples, energy over the runs that reached the goal"
            if cmp.risk_rows(result).get("energy p50 Wh")
            else ""
        )
        return "**Past the paper**: Pareto set over energy, time, max tilt and max slip" + (
            f"{monte_carlo}\n\n{risk}"
        )
