"""The base of the steps drawn on the grid (demonstration, prediction, trajectories): the map
on the left; on the right a status text and the legend of the glyphs the step uses."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical

from lfdtui.study.steps import InfoT
from lfdtui.tui.screens.base import StepView
from lfdtui.tui.widgets.grid import Cell, GridView
from lfdtui.tui.widgets.text import Plain, legend_text


class GridStepView(StepView[InfoT]):
    """A step on the scene's map; subclasses write `status_text` and call `draw`."""

    LEGEND: tuple[str, ...] = ()
    """The roles (`lfdtui.glyphs.ROLES`) the legend explains, in its order."""

    def legend_roles(self) -> tuple[str, ...]:
        return self.LEGEND

    def compose(self) -> ComposeResult:
        assert self.scene is not None, "a step on the map is shown with its scene"
        with Horizontal():
            with Vertical(id="grid-panel", classes="panel"):
                yield GridView(self.scene.world.map, self.host.glyphs, id="grid")
            with Vertical(id="side", classes="panel"):
                yield Plain("", id="status")
                yield Plain(legend_text(self.host.glyphs, self.legend_roles()), id="side-legend")

    def status_text(self) -> Text:
        """The side panel's text for the step as it is now."""
        return Text()

    def draw(
        self, marks: dict[Cell, tuple[str, str]], focus: Cell | None, status: Text | None = None
    ) -> None:
        """Show `marks` on the map (keeping `focus` in view), the status (default:
        `status_text()`) and the key bar."""
        self.query_one("#grid", GridView).show(marks, focus=focus)
        self.query_one("#status", Plain).update(
            status if status is not None else self.status_text()
        )
        self.host.refresh_bars()
