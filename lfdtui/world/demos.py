"""Demonstrations: a start, the intended actions pressed, and the states actually reached.

File format: ``{"demonstrations": [{"states": [[r, c], ...], "actions": ["up", ...]}]}``
with one more state than actions; each step must be a possible outcome of its action under
the slip dynamics, and the last state (only the last) must be a goal.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lfdtui.errors import DemoError
from lfdtui.textfile import read_text_file
from lfdtui.world.dynamics import GridWorld
from lfdtui.world.grid import ACTIONS

MAX_DEMO_BYTES = 16 << 20
"""A demonstrations file larger than this is refused."""


@dataclass(frozen=True)
class Demonstration:
    """`states` (L+1,) and `actions` (L,) as state and action indices."""

    states: tuple[int, ...]
    actions: tuple[int, ...]

    @property
    def start(self) -> int:
        return self.states[0]

    @property
    def terminal(self) -> int:
        return self.states[-1]

    def to_json(self, world: GridWorld) -> dict[str, Any]:
        return {
            "states": [list(world.map.cell(s)) for s in self.states],
            "actions": [ACTIONS[a] for a in self.actions],
        }


def check_demonstration(world: GridWorld, demo: Demonstration, where: str) -> None:
    """Raise DemoError if `demo` is impossible under `world`'s slip dynamics."""
    if len(demo.states) != len(demo.actions) + 1:
        raise DemoError(
            f"has {len(demo.states)} states and {len(demo.actions)} actions",
            where=where,
            hint="a demonstration has exactly one more state than actions",
        )
    if not demo.actions:
        raise DemoError(
            "has no actions", where=where, hint="start on a free cell and move to a goal"
        )
    for t, (s, a) in enumerate(zip(demo.states[:-1], demo.actions, strict=True)):
        if world.is_goal[s]:
            raise DemoError(
                f"step {t}: passes through goal {world.map.cell(s)} before its end",
                where=where,
                hint="a goal ends the demonstration",
            )
        nxt = demo.states[t + 1]
        if world.transition_probability(s, a, nxt) <= 0.0:
            raise DemoError(
                f"step {t}: {ACTIONS[a]!r} from {world.map.cell(s)} cannot lead to "
                f"{world.map.cell(nxt)}",
                where=where,
                hint="each move reaches the intended cell or a perpendicular one",
            )
    if not world.is_goal[demo.terminal]:
        raise DemoError(
            f"ends at {world.map.cell(demo.terminal)}, which is not a goal",
            where=where,
            hint="only demonstrations that reach a goal are valid",
        )


def parse_demonstrations(
    data: Any, world: GridWorld, source: str = "<demos>"
) -> list[Demonstration]:
    """Validate decoded JSON `data` against `world`; errors name the demonstration and step."""
    if not isinstance(data, dict) or not isinstance(data.get("demonstrations"), list):
        raise DemoError('expected an object {"demonstrations": [...]}', where=source)
    if not data["demonstrations"]:
        raise DemoError(
            "has no demonstrations",
            where=source,
            hint="a learner needs at least one demonstration that reaches a goal",
        )
    demos = []
    for i, item in enumerate(data["demonstrations"]):
        where = f"{source}: demonstration {i}"
        if not isinstance(item, dict):
            raise DemoError("is not an object with 'states' and 'actions'", where=where)
        raw_states, raw_actions = item.get("states"), item.get("actions")
        if not isinstance(raw_states, list) or not isinstance(raw_actions, list):
            raise DemoError("needs a 'states' list and an 'actions' list", where=where)
        states = []
        for t, cell in enumerate(raw_states):
            if (
                not isinstance(cell, list)
                or len(cell) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in cell)
            ):
                raise DemoError(f"state {t}: {cell!r} is not a [row, col] pair", where=where)
            try:
                states.append(world.map.state(tuple(cell)))
            except ValueError:
                raise DemoError(
                    f"state {t}: {cell} is a wall or outside the map", where=where
                ) from None
        actions = []
        for t, name in enumerate(raw_actions):
            if name not in ACTIONS:
                raise DemoError(
                    f"step {t}: unknown action {name!r}",
                    where=where,
                    hint="actions are " + ", ".join(ACTIONS),
                )
            actions.append(ACTIONS.index(name))
        demo = Demonstration(tuple(states), tuple(actions))
        check_demonstration(world, demo, where)
        demos.append(demo)
    return demos


def load_demonstrations(path: str | Path, world: GridWorld) -> list[Demonstration]:
    """Read and validate a demonstrations JSON file."""
    source = str(path)
    text = read_text_file(path, MAX_DEMO_BYTES, DemoError, "a demonstrations file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DemoError(
            f"invalid JSON: {exc.msg}", where=f"{source}:{exc.lineno}:{exc.colno}"
        ) from None
    except RecursionError:
        raise DemoError("invalid JSON: arrays or objects nested too deeply", where=source) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise DemoError(f"invalid JSON: {str(exc).split(';')[0]}", where=source) from None
    return parse_demonstrations(data, world, source)


def visit_counts(demos: list[Demonstration], n_states: int) -> np.ndarray:
    """(S,) mean number of visits per demonstration to each state (goal counted once)."""
    counts = np.zeros(n_states)
    for d in demos:
        np.add.at(counts, np.asarray(d.states), 1.0)
    return counts / max(len(demos), 1)
