"""Populations of simulated participants: a distribution for every teacher parameter.

A population file is TOML::

    [population]
    name = "default"
    description = "..."

    [parameters.beta]            # one table per parameter (see PARAMETERS)
    dist = "lognormal"           # fixed | normal | lognormal | beta | uniform
    median = 3.0                 # lognormal: median, sigma (of the log)
    sigma = 0.3
    min = 0.5                    # optional bounds (draws outside are drawn again)
    max = 10.0

Distribution keys: ``fixed``: value; ``normal``: mean, sd; ``lognormal``: median, sigma;
``beta``: a, b; ``uniform``: low, high. ``integer = true`` rounds the draw. A file may set
only some parameters: the others keep the shipped default population's distribution.
Unknown tables or keys are errors naming the file and key.

Each simulated participant draws its own parameters from the stream
``SeedSequence([session seed, PARAMETER_STREAM])``, one draw per parameter in the order of
PARAMETERS, so a participant's parameters depend only on its seed and the population.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from lfdtui.errors import LfdError
from lfdtui.textfile import read_text_file

PARAMETER_STREAM = 101
MAX_BYTES = 256 * 1024
MAX_REDRAWS = 1000
DEFAULT_NAME = "default"

PARAMETERS = {
    "beta": "driving noise: P(key) ~ exp(-beta * expected distance to the target after it)",
    "explore": "probability that a start is drawn anywhere instead of near the first start",
    "home_radius": "Manhattan radius (moves) of the region around the first start",
    "prefer_preferred": "probability that the first start is within reach of the preferred goal",
    "uptake": "probability (times the teacher's trust) that a lesson read from an explanation "
    "decides the next start",
    "memory_decay": "probability, per demonstration set, that a remembered cell of a seen "
    "explanatory trajectory is forgotten",
    "lapse_initial": "probability that an initial prediction is a guess (before practice)",
    "lapse_final": "probability that a final prediction is a guess",
    "certainty_mean": "the participant's own baseline certainty (1-7 scale)",
    "certainty_knowledge": "certainty added per knowledge level (guess 0 .. seen 3)",
    "certainty_noise": "sd of the certainty of one answer around the participant's level",
    "rt_read": "median seconds to read a page (statement, instructions, performance, ...)",
    "rt_choose_start": "median seconds to choose a demonstration's start cell",
    "rt_move": "median seconds per key press while demonstrating",
    "rt_explanation": "median seconds watching one set of explanatory trajectories",
    "rt_action_prediction": "median seconds per action prediction",
    "rt_goal_prediction": "median seconds per goal prediction",
    "rt_survey": "median seconds for a survey page",
    "rt_sigma": "sd of the log of one response time around the participant's median",
    "rt_uncertainty": "extra response time of a guessed prediction, as a fraction (known: 0)",
    "give_up_after": "invalid demonstrations in a row after which the participant starts "
    "afresh: the next start chosen as its first one, the region around it "
    "the new home",
}
"""Every teacher parameter a population gives a distribution, in drawing order."""

PROBABILITIES = (
    "explore",
    "prefer_preferred",
    "uptake",
    "memory_decay",
    "lapse_initial",
    "lapse_final",
)
RANGES = {
    **{k: (0.0, 1.0) for k in PROBABILITIES},
    "beta": (0.0, math.inf),
    "home_radius": (0.0, math.inf),
    "certainty_mean": (1.0, 7.0),
    "certainty_knowledge": (-6.0, 6.0),
    "certainty_noise": (0.0, math.inf),
    **{
        k: (0.01, math.inf)
        for k in PARAMETERS
        if k.startswith("rt_") and k not in ("rt_sigma", "rt_uncertainty")
    },
    "rt_sigma": (0.0, math.inf),
    "rt_uncertainty": (0.0, math.inf),
    "give_up_after": (1.0, math.inf),
}
"""What each parameter can mean; every distribution is bounded to its range."""

DISTRIBUTIONS = {
    "fixed": ("value",),
    "normal": ("mean", "sd"),
    "lognormal": ("median", "sigma"),
    "beta": ("a", "b"),
    "uniform": ("low", "high"),
}
OPTIONAL_KEYS = ("min", "max", "integer")


class PopulationError(LfdError):
    """A population file is malformed."""


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution: `dist` with its `params`, optional bounds, rounding."""

    dist: str
    params: tuple[float, ...]
    low: float = -math.inf
    high: float = math.inf
    integer: bool = False

    def draw(self, rng: np.random.Generator) -> float:
        """One value inside [low, high] (redrawn while outside; clipped after MAX_REDRAWS)."""
        for _ in range(MAX_REDRAWS):
            value = self._raw(rng)
            if self.integer:
                value = float(round(value))
            if self.low <= value <= self.high:
                return value
        return float(np.clip(value, self.low, self.high))

    def _raw(self, rng: np.random.Generator) -> float:
        p = self.params
        if self.dist == "fixed":
            return p[0]
        if self.dist == "normal":
            return float(rng.normal(p[0], p[1]))
        if self.dist == "lognormal":
            return float(p[0] * math.exp(rng.normal(0.0, p[1])))
        if self.dist == "beta":
            return float(rng.beta(p[0], p[1]))
        return float(rng.uniform(p[0], p[1]))

    def mean_sd(self, samples: int = 20000, seed: int = 0) -> tuple[float, float]:
        """Monte-Carlo mean and sd of the bounded distribution (for `population show`)."""
        rng = np.random.default_rng(seed)
        values = np.array([self.draw(rng) for _ in range(samples)])
        return float(values.mean()), float(values.std())

    def describe(self) -> str:
        names = DISTRIBUTIONS[self.dist]
        text = (
            f"{self.dist}("
            + ", ".join(f"{k}={v:g}" for k, v in zip(names, self.params, strict=True))
            + ")"
        )
        if self.low > -math.inf or self.high < math.inf:
            text += f" in [{self.low:g}, {self.high:g}]"
        return text + (", integer" if self.integer else "")

    def to_dict(self) -> dict:
        out: dict = {
            "dist": self.dist,
            **dict(zip(DISTRIBUTIONS[self.dist], self.params, strict=True)),
        }
        if self.low > -math.inf:
            out["min"] = self.low
        if self.high < math.inf:
            out["max"] = self.high
        if self.integer:
            out["integer"] = True
        return out


@dataclass(frozen=True)
class Population:
    """A named population: `parameters` maps every PARAMETERS name to its Distribution."""

    name: str
    description: str
    parameters: dict[str, Distribution]
    source: str
    text: str

    @property
    def sha256(self) -> str:
        """SHA-256 of the population file's exact text (logged in every simulated header)."""
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    def draw(self, seed: int) -> dict[str, float]:
        """The parameters of the participant whose session seed is `seed`."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), PARAMETER_STREAM]))
        drawn = {}
        for name in PARAMETERS:
            value = self.parameters[name].draw(rng)
            drawn[name] = int(value) if self.parameters[name].integer else value
        return drawn


def _default_text() -> str:
    return (resources.files("lfdtui.sim") / "data" / "default_population.toml").read_text("utf-8")


def load_population(path: str | Path | None) -> Population:
    """The population of the file at `path`, or the shipped default for None / "default"."""
    if path is None or str(path) == DEFAULT_NAME:
        return parse_population(_default_text(), "<default>")
    text = read_text_file(path, MAX_BYTES, PopulationError, "a population file")
    return parse_population(text, str(path))


def parse_population(text: str, source: str) -> Population:
    """Parse and check population TOML; missing parameters take the default's distribution."""
    data = _toml(text, source)
    unknown = sorted(set(data) - {"population", "parameters"})
    if unknown:
        raise PopulationError(
            f"unknown table {unknown[0]!r}",
            where=f"{source}: {unknown[0]}",
            hint="a population file has [population] and [parameters.NAME]",
        )
    meta = _table(data.get("population", {}), source, "population")
    extra = sorted(set(meta) - {"name", "description"})
    if extra:
        raise PopulationError(
            f"unknown key {extra[0]!r}",
            where=f"{source}: population.{extra[0]}",
            hint="[population] has name and description",
        )
    name = meta.get("name", DEFAULT_NAME if source == "<default>" else Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise PopulationError(
            "the name must be a non-empty string", where=f"{source}: population.name"
        )
    tables = _table(data.get("parameters", {}), source, "parameters")
    base = (
        {} if source == "<default>" else parse_population(_default_text(), "<default>").parameters
    )
    parameters = dict(base)
    for key, table in tables.items():
        if key not in PARAMETERS:
            raise PopulationError(
                f"unknown parameter {key!r}",
                where=f"{source}: parameters.{key}",
                hint="one of " + ", ".join(PARAMETERS),
            )
        parameters[key] = parse_distribution(table, f"{source}: parameters.{key}", RANGES[key])
    missing = [k for k in PARAMETERS if k not in parameters]
    if missing:
        raise PopulationError(f"no distribution for {missing[0]!r}", where=f"{source}: parameters")
    return Population(name, str(meta.get("description", "")), parameters, source, text)


def _toml(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PopulationError(f"not valid TOML: {exc}", where=source) from None
    except (ValueError, RecursionError) as exc:
        raise PopulationError(f"not valid TOML ({type(exc).__name__})", where=source) from None


def _table(value, source: str, key: str) -> dict:
    if not isinstance(value, dict):
        raise PopulationError("must be a table", where=f"{source}: {key}")
    return value


def _number(table: dict, key: str, where: str) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PopulationError(f"{key!r} must be a finite number", where=f"{where}.{key}")
    return float(value)


def parse_distribution(
    table, where: str, bounds: tuple[float, float] = (-math.inf, math.inf)
) -> Distribution:
    """One parameter's table -> Distribution bounded to `bounds` (PopulationError naming
    `where` and the key)."""
    if not isinstance(table, dict):
        raise PopulationError("must be a table with a 'dist' key", where=where)
    dist = table.get("dist")
    if dist not in DISTRIBUTIONS:
        raise PopulationError(
            f"unknown distribution {dist!r}",
            where=f"{where}.dist",
            hint="one of " + ", ".join(DISTRIBUTIONS),
        )
    names = DISTRIBUTIONS[dist]
    unknown = sorted(set(table) - {"dist", *names, *OPTIONAL_KEYS})
    if unknown:
        raise PopulationError(
            f"unknown key {unknown[0]!r} for a {dist} distribution",
            where=f"{where}.{unknown[0]}",
            hint="keys: " + ", ".join(names + OPTIONAL_KEYS),
        )
    params = tuple(_number(table, k, where) for k in names)
    low = _number(table, "min", where) if "min" in table else -math.inf
    high = _number(table, "max", where) if "max" in table else math.inf
    integer = table.get("integer", False)
    if not isinstance(integer, bool):
        raise PopulationError("'integer' must be true or false", where=f"{where}.integer")
    _check_params(dist, params, where)
    if dist == "uniform":
        low, high = max(low, params[0]), min(high, params[1])
    low, high = max(low, bounds[0]), min(high, bounds[1])
    if low > high:
        raise PopulationError(
            f"no value is allowed: [{low:g}, {high:g}] (the parameter's "
            f"range is [{bounds[0]:g}, {bounds[1]:g}])",
            where=where,
        )
    if dist == "fixed" and not low <= params[0] <= high:
        raise PopulationError(f"value {params[0]:g} is outside [min, max]", where=f"{where}.value")
    return Distribution(dist, params, low, high, integer)


def _check_params(dist: str, params: tuple[float, ...], where: str) -> None:
    if dist == "normal" and params[1] < 0:
        raise PopulationError("'sd' must be >= 0", where=f"{where}.sd")
    if dist == "lognormal" and (params[0] <= 0 or params[1] < 0):
        raise PopulationError("'median' must be > 0 and 'sigma' >= 0", where=where)
    if dist == "beta" and (params[0] <= 0 or params[1] <= 0):
        raise PopulationError("'a' and 'b' must be > 0", where=where)
    if dist == "uniform" and params[0] > params[1]:
        raise PopulationError("'low' must be <= 'high'", where=where)
