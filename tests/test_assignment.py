"""Randomised, concealed assignment: permuted blocks ordered by the folder's study secret."""

from __future__ import annotations

import json
import os
import stat

import pytest

from lfdtui.errors import LfdError
from lfdtui.store.ledger import SECRET_NAME, Ledger, _read_secret, permuted_block_condition
from lfdtui.store.session import Session, assignment_rule
from lfdtui.study.config import default_study, study_from_text


def _sequence(folder, n, block_size=4):
    ledger = Ledger(folder)
    return [ledger.assign(f"P{i:03d}", "auto", block_size=block_size) for i in range(n)]


def test_auto_assigns_permuted_blocks_each_balanced(tmp_path):
    got = _sequence(tmp_path, 40)
    blocks = [got[i : i + 4] for i in range(0, 40, 4)]
    assert all(sorted(block) == ["ef", "ef", "nf", "nf"] for block in blocks)
    assert len({tuple(block) for block in blocks}) > 1  # not one fixed pattern repeated
    assert got != ["ef", "nf"] * 20


def test_a_larger_block_size_is_balanced_per_block(tmp_path):
    got = _sequence(tmp_path, 24, block_size=8)
    assert all(got[i : i + 8].count("ef") == 4 for i in range(0, 24, 8))


def test_the_secret_is_created_once_private_and_orders_the_blocks(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    first = _sequence(a, 24)
    secret = (a / SECRET_NAME).read_text()
    assert stat.S_IMODE(os.stat(a / SECRET_NAME).st_mode) == 0o600
    assert _sequence(b, 24) != first  # another secret, another sequence
    assert (a / SECRET_NAME).read_text() == secret  # kept, not re-drawn
    same = tmp_path / "same"
    same.mkdir()
    (same / SECRET_NAME).write_text(secret)
    assert _sequence(same, 24) == first  # the secret alone decides the order


def test_the_next_condition_is_not_in_the_ledger_or_the_logs(tmp_path):
    """Two folders with the same ledger but different secrets assign differently: what the
    ledger (and so every log) shows does not tell the next condition."""
    a, b = tmp_path / "a", tmp_path / "b"
    _sequence(a, 1)
    b.mkdir()
    (b / SECRET_NAME).write_text("0" * 64)
    ledger_text = (a / "assignments.json").read_text()
    nexts = set()
    for secret in ("1" * 64, "2" * 64, "3" * 64, "4" * 64, "5" * 64, "6" * 64):
        (b / SECRET_NAME).write_text(secret)
        (b / "assignments.json").write_text(ledger_text)
        nexts.add(tuple(Ledger(b).assign(f"Q{i}", "auto") for i in range(3)))
    assert len(nexts) > 1
    secret = (a / SECRET_NAME).read_text().strip()
    assert secret not in ledger_text


def test_the_sequence_is_a_uniform_permutation_of_each_block():
    """Over many secrets every arrangement of a block of 4 occurs (6 of them), about equally."""
    seen: dict[tuple, int] = {}
    for n in range(600):
        block = tuple(permuted_block_condition(b"%d" % n, 4, slot) for slot in range(4))
        seen[block] = seen.get(block, 0) + 1
    assert len(seen) == 6 and min(seen.values()) > 60


def test_alternation_stays_a_named_rule(tmp_path):
    ledger = Ledger(tmp_path)
    got = [ledger.assign(f"P{i}", "auto", rule="alternation") for i in range(6)]
    assert got == ["ef", "nf"] * 3
    assert not (tmp_path / SECRET_NAME).exists()
    assert {r["rule"] for r in ledger.records()} == {"alternation"}


def test_an_existing_ledger_keeps_working(tmp_path):
    """A ledger written before rules were named: its records read as they were, blocks start
    at the next session, and a returning participant keeps their condition."""
    old = {
        "format": "lfdtui-assignments",
        "version": 1,
        "records": [
            {
                "participant": p,
                "condition": c,
                "mode": "auto",
                "assigned_utc": "2026-12-01T10:00:00.000Z",
                "completed_utc": "2026-12-01T11:00:00.000Z",
            }
            for p, c in (("A", "ef"), ("B", "nf"), ("C", "ef"))
        ],
    }
    (tmp_path / "assignments.json").write_text(json.dumps(old))
    ledger = Ledger(tmp_path)
    assert ledger.assign("C", "auto") == "ef"
    new = [ledger.assign(f"N{i}", "auto") for i in range(4)]
    assert sorted(new) == ["ef", "ef", "nf", "nf"]
    assert [r["participant"] for r in ledger.records()][:3] == ["A", "B", "C"]


def test_the_study_names_the_rule_and_checks_the_block_size():
    study = default_study()
    assert (study.assignment, study.block_size) == ("permuted_blocks", 4)
    alternation = study_from_text('[study]\nassignment = "alternation"\n')
    assert alternation.assignment == "alternation"
    with pytest.raises(LfdError, match="study.block_size"):
        study_from_text("[study]\nblock_size = 5\n")
    with pytest.raises(LfdError, match="study.assignment"):
        study_from_text('[study]\nassignment = "coin"\n')


def test_the_header_names_the_rule_in_force(tmp_path):
    session = Session.start(study_from_text("[study]\nblock_size = 6\n"), tmp_path, "P01")
    session.close()
    assert session.header["assignment"] == {"rule": "permuted_blocks", "block_size": 6}
    assert assignment_rule(session.header) == "permuted_blocks"
    old = Session.start(study_from_text('[study]\nassignment = "alternation"\n'), tmp_path, "P02")
    old.close()
    assert old.header["assignment"] == {"rule": "alternation"}
    assert assignment_rule({"type": "header", "schema": 2}) == "alternation"


def test_a_ghosts_place_in_the_blocks_goes_to_the_next_session_and_no_place_twice(tmp_path):
    """A's session runs, B's starts, C's is assigned while B's is alive; then B's log is
    gone before it ever finished (a ghost): D takes B's place, not C's."""
    config = study_from_text('[study]\nanimation = "none"\n')
    sessions = {}
    for participant in ("PA", "PB", "PC"):
        sessions[participant] = Session.start(config, tmp_path, participant, "auto", seed=1)
        sessions[participant].close()
    sessions["PB"].path.unlink()  # never completed, log gone: a ghost
    Session.start(config, tmp_path, "PD", "auto", seed=1).close()
    records = {r["participant"]: r for r in Ledger(tmp_path).records()}
    assert "PB" not in records
    assert [records[p]["slot"] for p in ("PA", "PC", "PD")] == [0, 2, 1]
    secret = _read_secret(tmp_path / SECRET_NAME)
    for participant in ("PA", "PC", "PD"):
        assert records[participant]["condition"] == permuted_block_condition(
            secret, 4, records[participant]["slot"]
        )
