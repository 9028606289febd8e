"""Within-participant designs: the study file's ``[design]`` table, the block orders, how the
ledger balances them, and what a block's session log names in its header.

A within design gives every participant two or more *blocks*, each a condition on its own map
(so that what is learnt on one map does not carry over), in an order counterbalanced across
participants::

    [design]
    kind = "within"
    blocks = [{condition = "ef", map = "default"}, {condition = "nf", map = "default180"}]
    order = "all"        # every order of the blocks; "latin": a balanced (Williams) square

Each block is one whole session log of the participant (the protocol from the statement to
the survey and debrief, on the block's map, in the block's condition), named
``P01_STUDY_b2_STAMP.jsonl`` and headed by a ``block`` record (`block_header`): its ``index``
(1-based), the ``count`` of blocks, the participant's ``order`` (the conditions, block by
block) and the ``design`` kind. The order is assigned by the ledger when block 1 starts, by the
study's assignment rule over the orders (`order_index`), and kept for every later block.
A study without a ``[design]`` (or with ``kind = "between"``) is the between-participants study
it always was; its logs name no block.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from lfdtui.study.vocab import CONDITIONS

BETWEEN, WITHIN = "between", "within"
DESIGN_KINDS = (BETWEEN, WITHIN)
"""``[design] kind`` values."""
ALL_ORDERS, LATIN = "all", "latin"
ORDER_RULES = (ALL_ORDERS, LATIN)
"""``[design] order`` values: every permutation of the blocks, or a Williams square (each
block once in every position, and each block directly after every other equally often)."""
MIN_BLOCKS, MAX_BLOCKS = 2, 6
BLOCK_KEYS = ("condition", "map")
"""The keys of one ``[design] blocks`` entry."""


@dataclass(frozen=True)
class Block:
    """One block of a within design: its condition on its map (a shipped name or a path)."""

    condition: str
    map: str


@dataclass(frozen=True)
class WithinDesign:
    """A validated within design: the blocks in the study file's order and the order rule."""

    blocks: tuple[Block, ...]
    order: str = ALL_ORDERS
    kind: str = WITHIN

    @property
    def count(self) -> int:
        return len(self.blocks)

    @property
    def orders(self) -> tuple[tuple[int, ...], ...]:
        """The block orders participants are balanced over: tuples of block indices (0-based)."""
        if self.order == LATIN:
            return williams_square(self.count)
        return tuple(itertools.permutations(range(self.count)))

    def conditions_in(self, order: int) -> tuple[str, ...]:
        """The conditions of order number `order`, block by block."""
        return tuple(self.blocks[i].condition for i in self.orders[order])

    def block_at(self, order: int, index: int) -> Block:
        """The `index`-th (1-based) block a participant of order number `order` does."""
        return self.blocks[self.orders[order][index - 1]]

    @classmethod
    def from_dict(cls, data: dict) -> WithinDesign:
        """Rebuild from `dataclasses.asdict` output (a logged study record)."""
        return cls(
            tuple(Block(**b) for b in data["blocks"]),
            data.get("order", ALL_ORDERS),
            data.get("kind", WITHIN),
        )


def williams_square(k: int) -> tuple[tuple[int, ...], ...]:
    """A Williams design for `k` treatments (Williams 1949): k rows for even k, 2k for odd k
    (the square and its mirror image). Every treatment is in every position equally often,
    and every ordered pair of different treatments is adjacent equally often."""
    first = [0]
    low, high = 1, k - 1
    while len(first) < k:
        first.append(low)
        low += 1
        if len(first) < k:
            first.append(high)
            high -= 1
    rows = [tuple((t + r) % k for t in first) for r in range(k)]
    if k % 2:
        rows += [tuple(reversed(row)) for row in rows]
    return tuple(rows)


# --------------------------------------------------------------------- the study file


def parse_design(
    table: dict,
    fail: Callable[[str, str, str | None], Exception],
    resolve_map: Callable[[str, str], str],
    arms: tuple[str, ...] = tuple(CONDITIONS),
) -> WithinDesign | None:
    """The ``[design]`` table (merged over the default's) as a design; None for ``between``.
    `fail(key, message, hint)` makes the error naming the key; `resolve_map(value, key)`
    resolves a block's map as ``world.map`` is resolved; `arms` are the study's conditions a
    block may name."""
    kind = table.get("kind")
    if kind not in DESIGN_KINDS:
        raise fail(
            "design.kind",
            f"{kind!r} is not one of the allowed values",
            'allowed: "between", "within"',
        )
    blocks = table.get("blocks")
    if not isinstance(blocks, list):
        raise fail("design.blocks", "must be an array of tables {condition = ..., map = ...}", None)
    if kind == BETWEEN:
        if blocks:
            raise fail(
                "design.blocks",
                "blocks are for a within design",
                'set kind = "within", or remove the blocks',
            )
        return None
    order = table.get("order")
    if order not in ORDER_RULES:
        raise fail(
            "design.order",
            f"{order!r} is not one of the allowed values",
            'allowed: "all" (every order), "latin" (a balanced Latin square)',
        )
    if not MIN_BLOCKS <= len(blocks) <= MAX_BLOCKS:
        raise fail(
            "design.blocks",
            f"a within design needs {MIN_BLOCKS} to {MAX_BLOCKS} blocks, got {len(blocks)}",
            None,
        )
    parsed = tuple(
        _block(entry, f"design.blocks[{i}]", fail, resolve_map, arms)
        for i, entry in enumerate(blocks)
    )
    for key, what in (("condition", "condition"), ("map", "map")):
        values = [getattr(b, key) for b in parsed]
        if twice := next((v for v in values if values.count(v) > 1), None):
            index = len(values) - 1 - values[::-1].index(twice)
            raise fail(
                f"design.blocks[{index}].{key}",
                f"{what} {twice!r} is in two blocks",
                "each block needs its own condition and its own map (so that learning "
                "does not carry over from one block to the next)",
            )
    return WithinDesign(parsed, order)


def _block(
    entry: Any,
    key: str,
    fail: Callable[[str, str, str | None], Exception],
    resolve_map: Callable[[str, str], str],
    arms: tuple[str, ...],
) -> Block:
    if not isinstance(entry, dict):
        raise fail(key, "must be a table {condition = ..., map = ...}", None)
    if unknown := [k for k in entry if k not in BLOCK_KEYS]:
        raise fail(f"{key}.{unknown[0]}", "unknown key", "a block has: condition, map")
    for name in BLOCK_KEYS:
        if not isinstance(entry.get(name), str) or not entry[name].strip():
            raise fail(
                f"{key}.{name}",
                "missing key" if name not in entry else "must be a non-empty string",
                "a block has: condition, map",
            )
    check_block_condition(entry["condition"], f"{key}.condition", fail, arms)
    return Block(entry["condition"], resolve_map(entry["map"], f"{key}.map"))


def check_block_condition(
    name: str, key: str, fail: Callable[[str, str, str | None], Exception], arms: tuple[str, ...]
) -> None:
    """The one check of a block's condition: it must be one of the study's `arms` (its
    ``[conditions.NAME]``, or EF and NF)."""
    allowed = arms
    if name not in allowed:
        raise fail(
            key,
            f"{name!r} is not a condition of this study",
            "allowed: " + ", ".join(f'"{c}"' for c in allowed),
        )


def check_block_size(
    design: WithinDesign | None,
    rule: str,
    block_size: int,
    fail: Callable[[str, str, str | None], Exception],
) -> None:
    """Permuted blocks of a within design hold every order equally often: `block_size` must be
    a multiple of the number of orders."""
    if design is None or rule != "permuted_blocks":
        return
    n = len(design.orders)
    if block_size % n:
        raise fail(
            "study.block_size",
            f"{block_size} is not a multiple of the design's {n} block orders",
            f"use a multiple of {n} (a permuted block holds every order equally often)",
        )


def design_of(config: Any) -> WithinDesign:
    """The within design of a study configuration (ValueError for a between study: the
    callers are a within study's)."""
    design = getattr(config, "design", None)
    if not isinstance(design, WithinDesign):
        raise ValueError(f"study {getattr(config, 'name', '?')!r} is not a within design")
    return design


def block_config(config: Any, order: int, index: int) -> Any:
    """The study configuration block `index` (1-based) of order number `order` runs: the
    study's, on the block's map."""
    return dataclasses.replace(config, map=design_of(config).block_at(order, index).map)


# ------------------------------------------------------------------- the session log


@dataclass(frozen=True)
class BlockRecord:
    """A log header's ``block`` record: the block's 1-based `index` of `count`, the
    participant's `order` (the conditions, block by block) and the `design` kind."""

    index: int
    count: int
    order: tuple[str, ...]
    design: str = WITHIN

    def fields(self) -> dict:
        """The record as a header writes it."""
        return {
            "design": self.design,
            "index": self.index,
            "count": self.count,
            "order": list(self.order),
        }

    @classmethod
    def of(cls, value: Any) -> BlockRecord | None:
        """The record of a header's ``block`` value; None when there is none or it is not a
        record of whole numbers and condition names (the log check reports that)."""
        if not isinstance(value, dict):
            return None
        index, count, order = value.get("index"), value.get("count"), value.get("order")
        if (
            not isinstance(index, int)
            or isinstance(index, bool)
            or not isinstance(count, int)
            or isinstance(count, bool)
            or not isinstance(order, list)
            or not all(isinstance(c, str) for c in order)
        ):
            return None
        return cls(index, count, tuple(order), str(value.get("design", WITHIN)))

    @property
    def condition(self) -> str | None:
        """The condition of this block (from the order), None when the order is short."""
        return self.order[self.index - 1] if 0 < self.index <= len(self.order) else None

    @property
    def last(self) -> bool:
        return self.index >= self.count

    def text(self) -> str:
        """ "2/2" for block 2 of 2."""
        return f"{self.index}/{self.count}"


def block_header(design: WithinDesign, order: int, index: int) -> dict:
    """The header's ``block`` record of block `index` (1-based) of order number `order`."""
    return BlockRecord(index, design.count, design.conditions_in(order), design.kind).fields()


def block_of(header: dict) -> BlockRecord | None:
    """A log header's ``block`` record, or None (a between-participants session)."""
    return BlockRecord.of(header.get("block"))


def block_index(header: dict) -> int | None:
    """The block's 1-based index a log header names, or None."""
    block = block_of(header)
    return block.index if block else None


def block_text(header: dict) -> str:
    """ "2/2" for block 2 of 2; "" for a session that is not a block."""
    block = block_of(header)
    return block.text() if block else ""


def block_problems(header: dict) -> list[str]:
    """What is wrong with a log header's block (`BlockRecord`) against itself, the header's
    condition and the logged study's design: a block out of range, an order that is not one
    condition per block, a condition or map that is not the block's; a within study's log
    without a block record, or a between study's with one."""
    logged = header.get("study")
    study: dict[str, Any] = logged if isinstance(logged, dict) else {}
    found = study.get("design")
    design: dict[str, Any] | None = found if isinstance(found, dict) else None
    if "block" not in header:
        return ["block: missing (the study is a within design)"] if design else []
    block = BlockRecord.of(header["block"])
    if block is None:
        return ["block: not a block record (index and count whole numbers, order conditions)"]
    if design is None:
        return ["block: the logged study is not a within design"]
    listed = design.get("blocks")
    blocks: list[Any] = listed if isinstance(listed, list) else []
    problems = []
    if not 1 <= block.index <= block.count or block.count != len(blocks):
        problems.append(f"block: {block.text()} is not a block of the study's {len(blocks)}")
    maps = {str(b.get("condition")): b.get("map") for b in blocks if isinstance(b, dict)}
    if sorted(block.order) != sorted(maps):
        problems.append(
            f"block: order {order_text(block.order)} is not one of each of the "
            f"study's conditions ({', '.join(map(str, maps))})"
        )
    elif block.condition != header.get("condition"):
        problems.append(
            f"block: condition {header.get('condition')!r} is not block "
            f"{block.index}'s in the order {order_text(block.order)}"
        )
    elif maps.get(str(block.condition)) != study.get("map"):
        problems.append(
            f"block: map {study.get('map')!r} is not the map of the "
            f"{block.condition} block ({maps.get(str(block.condition))!r})"
        )
    return problems


BLOCK_COLUMN, ORDER_COLUMN = "block", "block_order"
"""The analysis's per-participant columns of a within design's block: its position (1-based)
and the participant's order of conditions ("ef>nf")."""


def block_columns(header: dict) -> dict:
    """{block: 2, block_order: "nf>ef"} for a block's log; {} for a between session."""
    block = block_of(header)
    return (
        {} if block is None else {BLOCK_COLUMN: block.index, ORDER_COLUMN: order_text(block.order)}
    )


def order_text(order) -> str:
    """An order as tables show it: "ef>nf"."""
    return ">".join(str(c) for c in order) if isinstance(order, (list, tuple)) else ""


# ---------------------------------------------------------------------- balancing


def permuted_block_order(secret: bytes, block_size: int, position: int, n_orders: int) -> int:
    """The order number of the `position`-th (0-based) participant under permuted blocks:
    block ``position // block_size`` holds each of the `n_orders` orders equally often, in
    the order of the slots' HMAC-SHA256 under `secret` (unpredictable without it)."""
    block, slot = divmod(position, block_size)
    orders = [o for o in range(n_orders) for _ in range(block_size // n_orders)]
    ranked = sorted(
        range(block_size),
        key=lambda s: hmac.new(
            secret,
            f"lfdtui permuted orders {n_orders}:{block_size}:{block}:{s}".encode(),
            hashlib.sha256,
        ).digest(),
    )
    return orders[ranked.index(slot)]


def alternation_order(first_blocks: list[dict], n_orders: int) -> int:
    """The order with fewest participants so far (records of block 1), on a tie the one with
    fewer completed, then the lowest number (predictable: the study file's option)."""

    def load(o: int) -> tuple[int, int, int]:
        mine = [r for r in first_blocks if r.get("order") == o]
        return (len(mine), sum(r.get("completed_utc") is not None for r in mine), o)

    return min(range(n_orders), key=load)
