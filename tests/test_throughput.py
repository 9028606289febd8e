"""The throughput benchmark's power-path variant and the per-process costs it avoids."""

from __future__ import annotations

from lfdtui.sim.memory import simulate_in_memory
from lfdtui.sim.population import load_population
from lfdtui.sim.throughput import _session_args, measure
from lfdtui.store.log import versions
from lfdtui.study.config import load_study


def test_versions_are_read_once_but_every_caller_gets_its_own_dict():
    first = versions()
    first["scipy"] = "changed by a caller"
    again = versions()
    assert again["scipy"] != "changed by a caller"
    assert set(again) == {"lfdtui", "python", "numpy", "scipy"}


def test_after_variant_counts_the_sets_of_the_power_path_and_the_learner_share():
    row = measure("after", 2, workers=1)
    config, population = load_study(None), load_population(None)
    sets = 0
    for seed in range(2):
        participant, condition, seed = _session_args(seed)
        log = simulate_in_memory(config, participant, condition, seed, "adaptive", population)
        sets += sum(1 for e in log.events if e["type"] == "learned")
    assert row["sessions"] == 2 and row["sets"] == sets
    assert row["sets"] >= 2 * config.min_sets
    assert 0.0 < row["learner_share"] < 1.0
    assert 0.0 < row["cpu_per_session"] <= row["seconds"] / 2 * 1.05  # one process, 2 sessions
    assert row["sessions_per_s"] == row["sessions"] / row["seconds"]
