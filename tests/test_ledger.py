"""The condition-assignment ledger: balanced, persistent, atomic and safe across processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time

import pytest

from lfdtui.errors import LfdError
from lfdtui.store.ledger import Ledger


def test_auto_alternates(tmp_path):
    ledger = Ledger(tmp_path)
    got = [ledger.assign(f"P{i:02d}", "auto", rule="alternation") for i in range(6)]
    assert got == ["ef", "nf", "ef", "nf", "ef", "nf"]
    assert ledger.counts() == {
        "ef": {"assigned": 3, "completed": 0},
        "nf": {"assigned": 3, "completed": 0},
    }


def test_auto_balances_after_forced_assignments(tmp_path):
    ledger = Ledger(tmp_path)
    assert ledger.assign("A", "ef") == "ef"
    assert ledger.assign("B", "ef") == "ef"
    assert ledger.assign("C", "ef") == "ef"
    assert [ledger.assign(p, "auto", rule="alternation") for p in ("D", "E", "F", "G")] == [
        "nf",
        "nf",
        "nf",
        "ef",
    ]


def test_tie_on_assigned_goes_to_fewer_completed(tmp_path):
    ledger = Ledger(tmp_path)
    ledger.assign("A", "auto", rule="alternation")  # ef
    ledger.assign("B", "auto", rule="alternation")  # nf
    ledger.mark_completed("A")
    # 1 assigned each; ef has 1 completed, nf 0 -> nf
    assert ledger.assign("C", "auto", rule="alternation") == "nf"


def test_counts_assigned_and_completed_separately(tmp_path):
    ledger = Ledger(tmp_path)
    for p in ("A", "B", "C"):
        ledger.assign(p, "auto", rule="alternation")  # ef, nf, ef
    ledger.mark_completed("C")
    ledger.mark_completed("C")  # idempotent
    ledger.mark_completed("B")
    assert ledger.counts() == {
        "ef": {"assigned": 2, "completed": 1},
        "nf": {"assigned": 1, "completed": 1},
    }
    # persistent: a fresh Ledger object reads the same file
    assert Ledger(tmp_path).counts() == ledger.counts()
    records = json.loads((tmp_path / "assignments.json").read_text())["records"]
    assert [(r["participant"], r["condition"]) for r in records] == [
        ("A", "ef"),
        ("B", "nf"),
        ("C", "ef"),
    ]
    assert all(r["assigned_utc"].endswith("Z") for r in records)
    assert records[0]["completed_utc"] is None and records[2]["completed_utc"].endswith("Z")


def test_returning_participant_keeps_their_condition(tmp_path):
    ledger = Ledger(tmp_path)
    assert ledger.assign("A", "auto", rule="alternation") == "ef"
    assert (
        ledger.assign("A", "auto", rule="alternation") == "ef"
    )  # a restarted session stays in its condition
    assert ledger.counts()["ef"]["assigned"] == 2
    assert ledger.assign("B", "auto", rule="alternation") == "nf"


def test_mark_completed_unknown_participant(tmp_path):
    with pytest.raises(LfdError, match="no assignment"):
        Ledger(tmp_path).mark_completed("nobody")


def test_bad_mode_and_bad_id(tmp_path):
    ledger = Ledger(tmp_path)
    with pytest.raises(LfdError) as info:
        ledger.assign("A", "both")
    assert "ef, nf or auto" in info.value.hint
    with pytest.raises(LfdError):
        ledger.assign("../A", "auto")
    assert ledger.counts() == {
        "ef": {"assigned": 0, "completed": 0},
        "nf": {"assigned": 0, "completed": 0},
    }


@pytest.mark.parametrize(
    "content",
    [
        '{"records": [',
        "[]",
        '{"format": "lfdtui-assignments", "version": 1, "records": [{"participant": "A"}]}',
        "",
    ],
)
def test_corrupt_ledger_is_an_error_and_is_kept(tmp_path, content):
    path = tmp_path / "assignments.json"
    path.write_text(content)
    ledger = Ledger(tmp_path)
    for call in (lambda: ledger.assign("B", "auto"), ledger.counts):
        with pytest.raises(LfdError) as info:
            call()
        assert info.value.where == str(path) and "corrupt" in info.value.message
    assert path.read_text() == content  # never reset


def test_write_is_atomic(tmp_path, monkeypatch):
    ledger = Ledger(tmp_path)
    ledger.assign("A", "auto")
    before = (tmp_path / "assignments.json").read_bytes()

    def fail(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("lfdtui.store.ledger.os.replace", fail)
    with pytest.raises(LfdError, match="unchanged"):
        ledger.assign("B", "auto")
    assert (tmp_path / "assignments.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "assignment_secret",
        "assignments.json",
        "assignments.json.lock",
    ]


WORKER = textwrap.dedent("""
    import sys, time
    from lfdtui.store.ledger import Ledger
    folder, pid, go = sys.argv[1], sys.argv[2], float(sys.argv[3])
    while time.time() < go:
        time.sleep(0.001)
    print(Ledger(folder).assign(pid, "auto"))
""")


def test_twenty_concurrent_processes_balance_exactly(tmp_path):
    go = time.time() + 1.5  # every process starts assigning at the same moment
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", WORKER, str(tmp_path), f"P{i:02d}", str(go)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for i in range(20)
    ]
    outputs = []
    for proc in procs:
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        outputs.append(out.strip())
    assert sorted(outputs) == ["ef"] * 10 + ["nf"] * 10
    records = Ledger(tmp_path).records()
    assert len(records) == 20
    assert sorted(r["participant"] for r in records) == [f"P{i:02d}" for i in range(20)]
    assert Ledger(tmp_path).counts() == {
        "ef": {"assigned": 10, "completed": 0},
        "nf": {"assigned": 10, "completed": 0},
    }
    # every process got the condition its record says
    by_pid = {r["participant"]: r["condition"] for r in records}
    assert [by_pid[f"P{i:02d}"] for i in range(20)] == outputs
