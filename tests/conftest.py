"""Shared helpers for the learning-core tests: tiny maps from text, demonstrations from cells."""

from __future__ import annotations

import pytest

from lfdtui.study.config import study_from_text
from lfdtui.world import ACTIONS, Demonstration, GridWorld, load_map, parse_map
from lfdtui.world.demos import check_demonstration


def make_world(text: str, slip: float = 0.2, source: str = "test.txt") -> GridWorld:
    """A GridWorld from map text (leading/trailing blank lines and indentation removed)."""
    lines = [line.strip() for line in text.strip("\n").splitlines()]
    return GridWorld(parse_map("\n".join(lines) + "\n", source=source), slip=slip)


def make_demo(world: GridWorld, cells: list[tuple[int, int]], actions: str | list[str]) -> Demonstration:
    """A checked demonstration from its (row, col) cells and action names (or initials u/d/l/r)."""
    if isinstance(actions, str):
        initials = {name[0]: name for name in ACTIONS}
        actions = [initials[ch] for ch in actions]
    demo = Demonstration(tuple(world.map.state(c) for c in cells),
                         tuple(ACTIONS.index(a) for a in actions))
    check_demonstration(world, demo, "test demo")
    return demo


@pytest.fixture(scope="session")
def default_world() -> GridWorld:
    return GridWorld(load_map("default"), slip=0.2)


SMALL_STUDY = """
[study]
animation = "none"
[demonstrations]
per_set = 2
[protocol]
max_sets = 2
min_sets = 2
"""
"""A quick study for app tests: two demonstrations per set, two sets, no animation."""


@pytest.fixture(scope="module")
def small_config():
    return study_from_text(SMALL_STUDY)


def cut_log_as_killed(path, data: bytes) -> None:
    """Replace the log at `path` by `data`, a prefix of it, as a kill at that point leaves it:
    the ledger's copy of the chain head follows the log (the ledger is updated after each
    line, so a kill never leaves it ahead of the log). Without this a cut is a cut tail."""
    from lfdtui.study.chain import chain_of_header
    from lfdtui.study.ledger import Ledger
    from lfdtui.study.log import read_log

    path.write_bytes(data)
    log = read_log(path)
    chain, _ = chain_of_header(log.header)
    Ledger(path.parent).record_head(log.header["participant"], path.name, len(log.raw_lines),
                                    chain.digest(log.raw_lines[-1]))


def rechain_log(path) -> None:
    """Recompute the (unkeyed) hash chain of the log at `path` after a hand edit, as a forger
    without a key could: for tests of what the checks beyond the chain find."""
    import json

    from lfdtui.study.chain import Chain
    from lfdtui.study.log import encode_line

    records = [json.loads(line) for line in path.read_bytes().splitlines()]
    chain, previous, out = Chain(None), None, []
    for record in records:
        if previous is not None and "prev" in record:
            record["prev"] = chain.digest(previous)
        line = encode_line(record)
        out.append(line)
        previous = line[:-1]
    path.write_bytes(b"".join(out))
