"""Maps and the grid-world MDP (stochastic and noise-free dynamics). Depends on numpy only."""

from lfdtui.world.demos import Demonstration, load_demonstrations, parse_demonstrations
from lfdtui.world.dynamics import GridWorld
from lfdtui.world.grid import ACTIONS, Cell, GridMap, load_map, parse_map, shipped_maps

__all__ = [
    "ACTIONS",
    "Cell",
    "GridMap",
    "GridWorld",
    "Demonstration",
    "load_map",
    "parse_map",
    "shipped_maps",
    "load_demonstrations",
    "parse_demonstrations",
]
