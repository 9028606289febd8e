"""A within design's participant, block after block: where they stand, and the next block's
session (`lfdtui.study.design` has the design; each block is an ordinary `Session`).

A participant's blocks run in the order the ledger gave at block 1; block k + 1 starts once
block k is completed (`lfdtui run` and `lfdtui resume` go on to it, and so does a simulated
participant). A block that ended otherwise (declined, aborted) ends the participant's part:
no later block starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lfdtui.store.log_reader import find_sessions, read_header
from lfdtui.store.session import RESUMABLE_ENDS, Session, _ended_how
from lfdtui.study.config import StudyConfig
from lfdtui.study.design import block_index, design_of
from lfdtui.study.vocab import SessionEnd


@dataclass(frozen=True)
class BlockState:
    """Where a within participant stands: `latest` is the latest block's number (0: none
    yet) and `how` how it ended (None: not ended, i.e. resumable); `count` blocks in all."""

    latest: int
    how: str | None
    count: int

    @property
    def next_block(self) -> int | None:
        """The block to start now: 1 when none has started, k + 1 after a completed block k
        < count; None otherwise (a block to resume, or the participant's part is over)."""
        if self.latest == 0:
            return 1
        if self.how == SessionEnd.COMPLETED and self.latest < self.count:
            return self.latest + 1
        return None

    @property
    def resumable(self) -> bool:
        """Whether the latest block is to be resumed (it has not ended, or ended by a quit)."""
        return self.latest > 0 and (self.how is None or self.how in RESUMABLE_ENDS)

    @property
    def finished(self) -> bool:
        return not self.resumable and self.next_block is None


def block_state(sessions_dir: Path, participant: str, config: StudyConfig) -> BlockState:
    """`participant`'s `BlockState` in `sessions_dir` under the within design of `config`."""
    latest, path = 0, None
    for log in find_sessions(sessions_dir, participant) if Path(sessions_dir).is_dir() else []:
        index = block_index(read_header(log) or {}) or 0
        if index >= latest:
            latest, path = index, log
    how = _ended_how(path) if path is not None else None
    return BlockState(latest, how, design_of(config).count)


def start_next_block(
    config: StudyConfig, sessions_dir: Path, participant: str, **start_options
) -> Session | None:
    """The session of `participant`'s next block (`BlockState.next_block`), started with
    `start_options` (`Session.start`'s); None when no block is to start now."""
    block = block_state(sessions_dir, participant, config).next_block
    if block is None:
        return None
    return Session.start(config, sessions_dir, participant, block=block, **start_options)


def state_problem(state: BlockState, participant: str, resume: str) -> str | None:
    """What `lfdtui run` says to a within participant who has blocks already (None: start
    the next block): resume the latest, or that their part is over. `resume` is the resume
    command line."""
    if state.resumable:
        return (
            f"participant {participant} is in block {state.latest} of {state.count}; "
            f"continue it with: {resume}"
        )
    if state.next_block is None:
        return (
            f"participant {participant} already took part (block {state.latest} of "
            f"{state.count} {state.how}); give this participant a new id"
        )
    return None
