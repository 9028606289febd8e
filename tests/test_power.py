"""`lfdtui power`: Wilson intervals, power tables, and the same bits on every executor —
in this process, on an embedded LocalCluster, and on a real `dask scheduler` with two
`dask worker` processes on 127.0.0.1, one of which is killed mid-run."""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.analysis.power import participant_seeds, power_figure, power_rows, smallest_n, wilson

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first

ENV = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", "")}
RUN = ("--n", "3,4", "--studies", "2", "--teacher", "null", "--seed", "3")


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=900,
    )


def study_files(out: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(out)): p.read_bytes() for p in sorted((out / "studies").rglob("*.json"))
    }


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("study") / "small.toml"
    path.write_text(SMALL_STUDY)
    return path


@pytest.fixture(scope="module")
def inline_run(study, tmp_path_factory) -> Path:
    """The reference: the run with --jobs 1 (no cluster)."""
    out = tmp_path_factory.mktemp("inline") / "power"
    result = lfdtui("power", *RUN, "--study", str(study), "--out", str(out), "--jobs", "1")
    assert result.returncode == 0, result.stderr
    return out


def test_wilson_interval_known_values():
    low, high = wilson(8, 10)
    assert (round(low, 4), round(high, 4)) == (0.4902, 0.9433)
    assert wilson(0, 20)[0] == 0.0 and round(wilson(0, 20)[1], 4) == 0.1611
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_wilson_interval_always_contains_the_proportion():
    # at 0 and at the number of trials the bounds are 0 and 1 exactly: in floating point
    # they came out 1e-17 beyond, and the power figure's error bars were negative (a crash)
    for trials in range(1, 400):
        for successes in (0, 1, trials // 2, trials - 1, trials):
            low, high = wilson(successes, trials)
            assert 0.0 <= low <= successes / trials <= high <= 1.0
    assert wilson(0, 7)[0] == 0.0 and wilson(10, 10)[1] == 1.0


def test_power_figure_draws_studies_that_were_all_significant(tmp_path):
    rows = power_rows(
        [
            {
                "teacher": "adaptive",
                "n": 13,
                "study": i,
                "tests": [
                    {
                        "test": "mann_whitney",
                        "metric": "n_demonstrations",
                        "condition": "ef_vs_nf",
                        "p": 0.001,
                    }
                ],
            }
            for i in range(13)
        ]
    )
    assert rows[0]["power"] == 1.0
    paths = power_figure(rows, tmp_path / "power_curve", 0.05, 0.8)
    assert sorted(p.suffix for p in paths) == [".png", ".svg"] and all(p.exists() for p in paths)


def test_power_rows_and_smallest_n():
    def result(n, study, p):
        return {
            "teacher": "adaptive",
            "n": n,
            "study": study,
            "tests": [{"test": "mann_whitney", "metric": "m", "condition": "ef_vs_nf", "p": p}],
        }

    results = [result(10, i, 0.01 if i < 6 else 0.2) for i in range(10)] + [
        result(20, i, 0.01 if i < 9 else float("nan")) for i in range(10)
    ]
    rows = power_rows(results, alpha=0.05)
    assert [(r["n_per_group"], r["significant"], r["power"], r["untestable"]) for r in rows] == [
        (10, 6, 0.6, 0),
        (20, 9, 0.9, 1),
    ]
    (best,) = smallest_n(rows, 0.8)
    assert best["n_for_target"] == 20 and best["n_for_target_ci"] is None


def test_participant_seeds_are_fixed_by_seed_n_and_study():
    assert participant_seeds(1, 3, 0) == participant_seeds(1, 3, 0)
    assert participant_seeds(1, 3, 0) != participant_seeds(1, 3, 1)
    seeds = participant_seeds(1, 3, 0)
    assert all(0 <= s < 2**63 for s in seeds) and len(seeds) == 6


def test_outputs_of_a_run(inline_run):
    files = study_files(inline_run)
    assert len(files) == 4
    csv = (inline_run / "power.csv").read_text().splitlines()
    assert csv[0].startswith(
        "teacher,test,metric,condition,n_per_group,studies,significant,power,ci_low"
    )
    assert any(line.startswith("null,mann_whitney,n_demonstrations,ef_vs_nf,3,2,") for line in csv)
    summary = (inline_run / "power.md").read_text()
    assert "## False-positive rate (teacher null" in summary
    assert (inline_run / "power_curve.png").stat().st_size > 10_000
    assert (inline_run / "power_curve.svg").read_text().startswith("<?xml")
    assert not (inline_run / "logs").exists()  # summaries only by default


def test_local_cluster_gives_the_same_bits_and_a_rerun_resumes(inline_run, study, tmp_path):
    out = tmp_path / "power"
    result = lfdtui("power", *RUN, "--study", str(study), "--out", str(out), "--jobs", "2")
    assert result.returncode == 0, result.stderr
    assert "a local Dask cluster of 2 worker processes" in result.stderr
    assert study_files(out) == study_files(inline_run)
    assert (out / "power.csv").read_bytes() == (inline_run / "power.csv").read_bytes()
    lost = out / "studies" / "null" / "n004" / "study-0001.json"
    lost.unlink()
    again = lfdtui("power", *RUN, "--study", str(study), "--out", str(out), "--jobs", "1")
    assert again.returncode == 0, again.stderr
    assert "resuming: 3 of 4 studies already finished" in again.stderr
    assert "running 1 studies (8 sessions)" in again.stderr
    assert study_files(out) == study_files(inline_run)


def test_keep_logs_writes_checkable_logs_with_the_same_summaries(inline_run, study, tmp_path):
    out = tmp_path / "power"
    result = lfdtui(
        "power",
        "--n",
        "3",
        "--studies",
        "1",
        "--teacher",
        "null",
        "--seed",
        "3",
        "--study",
        str(study),
        "--out",
        str(out),
        "--jobs",
        "1",
        "--keep-logs",
    )
    assert result.returncode == 0, result.stderr
    logs = sorted((out / "logs").rglob("*.jsonl"))
    assert len(logs) == 6
    check = lfdtui("log", "check", *map(str, logs))
    assert check.returncode == 0, check.stdout
    name = "studies/null/n003/study-0000.json"
    assert study_files(out)[name] == study_files(inline_run)[name]


def test_a_different_run_in_the_same_folder_is_refused(inline_run, study):
    result = lfdtui(
        "power", *RUN[:-1], "4", "--study", str(study), "--out", str(inline_run), "--jobs", "1"
    )
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"error: {inline_run}: this folder holds a different power "
        "run (seed differs) (use another --out folder, or the same "
        "seed, study and population)"
    )


def test_report_only_writes_the_outputs_of_the_finished_studies_and_runs_none(
    inline_run, study, tmp_path
):
    out = tmp_path / "power"
    out.mkdir()
    (out / "power-run.json").write_bytes((inline_run / "power-run.json").read_bytes())
    for name, data in study_files(inline_run).items():
        if name != "studies/null/n004/study-0001.json":  # one study not finished yet
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            (out / name).write_bytes(data)
    result = lfdtui("power", *RUN, "--study", str(study), "--out", str(out), "--report-only")
    assert result.returncode == 0, result.stderr
    assert "reporting 3 finished studies (1 not run)" in result.stderr
    assert len(study_files(out)) == 3  # nothing simulated
    csv = (out / "power.csv").read_text().splitlines()
    assert any(line.startswith("null,mann_whitney,n_demonstrations,ef_vs_nf,3,2,") for line in csv)
    assert any(line.startswith("null,mann_whitney,n_demonstrations,ef_vs_nf,4,1,") for line in csv)
    assert (out / "power-run.json").read_bytes() == (inline_run / "power-run.json").read_bytes()
    empty = tmp_path / "empty"
    refused = lfdtui("power", *RUN, "--study", str(study), "--out", str(empty), "--report-only")
    assert refused.returncode == 2
    assert refused.stderr.strip() == (
        f"error: {empty}: no power run in this folder (run lfdtui "
        "power without --report-only first)"
    )
    assert not empty.exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dask", *args],
        env=ENV,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _wait_for_listening(
    port: int, process: subprocess.Popen, log: Path, timeout: float = 60
) -> None:
    """Until `process` accepts connections on 127.0.0.1:`port` (its log shown if it exits)."""
    deadline = time.monotonic() + timeout
    while True:
        assert process.poll() is None, log.read_text()
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            assert time.monotonic() < deadline, f"nothing listens on {port}:\n{log.read_text()}"
            time.sleep(0.1)


def _wait_for_workers(address: str, count: int, timeout: float = 120) -> None:
    from dask.distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(count, timeout=timeout)


def test_real_scheduler_two_workers_one_killed(inline_run, study, tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    processes = [
        _start(
            ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            tmp_path / "scheduler.log",
        )
    ]
    try:
        _wait_for_listening(port, processes[0], tmp_path / "scheduler.log")
        workers = [
            _start(
                [
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--name",
                    f"w{i}",
                ],
                tmp_path / f"worker{i}.log",
            )
            for i in range(2)
        ]
        processes += workers
        _wait_for_workers(address, 2)
        out = tmp_path / "power"
        run = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "lfdtui",
                "power",
                *RUN,
                "--study",
                str(study),
                "--out",
                str(out),
                "--scheduler",
                address,
            ],
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 600
        while not list((out / "studies").rglob("*.json")) and time.monotonic() < deadline:
            assert run.poll() is None, run.stderr.read()
            time.sleep(0.2)
        finished_before = study_files(out)
        assert finished_before, "no study finished"
        os.killpg(workers[0].pid, signal.SIGKILL)  # a worker dies mid-run
        stdout, stderr = run.communicate(timeout=900)
        assert run.returncode == 0, stderr
        assert f"the Dask cluster at {address}" in stderr
        after = study_files(out)
        assert all(after[name] == data for name, data in finished_before.items())  # none lost
        assert after == study_files(inline_run)  # and the same bits as --jobs 1
        assert (out / "power.csv").read_bytes() == (inline_run / "power.csv").read_bytes()
    finally:
        for process in processes:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.wait(timeout=30)


def test_calibrate_from_a_power_run_needs_its_n_13_studies(inline_run):
    result = lfdtui("population", "calibrate", "--from-power", str(inline_run), "--teacher", "null")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"error: {inline_run}: fewer than 2 finished n = 13 "
        "studies of teacher 'null' (run lfdtui power with --n "
        "including 13)"
    )


def test_a_hostile_population_or_study_name_is_plain_text_in_the_markdown():
    """A population file names itself with any string, and --report-only reads the run from
    the output folder: neither may put a link, HTML or a table break into the reports."""
    from lfdtui.analysis.calibration import calibration_markdown
    from lfdtui.analysis.power import power_markdown

    hostile = "x`](javascript:alert(1)) <iframe src=e> | y"
    run = {
        "target": 0.8,
        "alpha": 0.05,
        "teachers": ["adaptive"],
        "population": hostile,
        "population_sha256": "0" * 64,
        "study": hostile,
        "study_sha256": "1" * 64,
        "seed": 1,
        "sizes": [13],
    }
    for text in (power_markdown([], run, []), calibration_markdown([], 4, hostile)):
        assert "<iframe" not in text and not re.search(r"(?<!\\)\]\(javascript", text)
        assert r"\](javascript" in text and "&lt;iframe src=e&gt;" in text and r"\|" in text
