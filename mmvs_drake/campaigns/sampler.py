"""The cases of a campaign: ``--vary KEY=DIST`` parsed, and sampled per run from one seed.

``KEY`` is a scenario field as ``--set`` takes it: a dotted path (``target.speed_mps``,
``controller.initial_chi_error``: χ̂(0) = (1 + e)·χ on the platform's parameters), its
last part optionally indexed (``q0[2]``, the initial heading ψ).
``DIST`` is one of

- ``uniform(a,b)``: uniform on [a, b);
- ``normal(m,s)``: normal with mean m and standard deviation s;
- ``choice(a,b,…)``: one of the values, each as likely (YAML scalars: 0.1, true, arc);
- ``[a,b,…]``: a list: run i takes entry i mod its length (a sweep over given values).

Run i of a campaign with seed S draws its scenario seed and each key's value from its
own stream, ``numpy.random.SeedSequence([S, i])`` and ``SeedSequence([S, i, crc32(KEY)])``:
a run's case depends on S, i and its keys only, not on the number of runs nor on the
other keys, so a campaign can be reproduced, extended, or given one more key.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass

import numpy as np
import yaml

from mmvs_drake.scenarios.scenario import parse_override

#: The largest scenario seed drawn (seeds are 0 … 2³¹ − 1).
MAX_SEED = 2**31 - 1
DISTRIBUTIONS = ("uniform", "normal", "choice")
_CALL = re.compile(r"^(?P<name>[a-z]+)\((?P<args>.*)\)$", re.DOTALL)


@dataclass(frozen=True)
class Distribution:
    """One ``DIST``: ``kind`` is ``uniform``, ``normal``, ``choice`` or ``list``."""

    kind: str
    args: tuple

    def sample(self, rng: np.random.Generator, index: int):
        """The value of run ``index`` drawn from ``rng`` (a list ignores ``rng``)."""
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        if self.kind == "choice":
            return self.args[int(rng.integers(len(self.args)))]
        return self.args[index % len(self.args)]


def _values(text: str, where: str) -> tuple:
    try:
        values = yaml.safe_load(f"[{text}]")
    except yaml.YAMLError:
        raise ValueError(f"{where}: the arguments {text!r} are not YAML values") from None
    if not values or any(isinstance(v, (list, dict)) or v is None for v in values):
        raise ValueError(f"{where}: expects one or more scalar values, got {text!r}")
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numbers and any(isinstance(v, float) for v in values):
        return tuple(float(v) for v in values)  # one column type in the table
    if len({type(v) for v in values}) > 1:
        return tuple(str(v) for v in values)
    return tuple(values)


def _numbers(values: tuple, where: str) -> tuple[float, float]:
    if len(values) != 2 or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in values
    ):
        raise ValueError(f"{where}: expects two finite numbers, got {list(values)}")
    return float(values[0]), float(values[1])


def parse_distribution(text: str, where: str = "--vary") -> Distribution:
    """A ``DIST`` text as a :class:`Distribution` (module docstring).

    Raises
    ------
    ValueError
        Naming ``where`` and what is wrong (an unknown distribution, a bad bound).
    """
    text = text.strip()
    if text.startswith("[") and text.endswith("]"):
        return Distribution("list", _values(text[1:-1], where))
    match = _CALL.match(text)
    if match is None or match["name"] not in DISTRIBUTIONS:
        raise ValueError(
            f"{where}: {text!r} is not a distribution; expected uniform(a,b), normal(m,s), "
            "choice(a,b,...) or a list [a,b,...]"
        )
    name, values = match["name"], _values(match["args"], where)
    if name == "choice":
        return Distribution("choice", values)
    a, b = _numbers(values, f"{where} {name}")
    if name == "uniform" and not a < b:
        raise ValueError(f"{where}: uniform(a,b) needs a < b, got {text!r}")
    if name == "normal" and not b > 0:
        raise ValueError(f"{where}: normal(m,s) needs s > 0, got {text!r}")
    return Distribution(name, (a, b))


def parse_vary(text: str) -> tuple[str, Distribution]:
    """``KEY=DIST`` as (KEY, :class:`Distribution`); KEY checked as ``--set`` checks it."""
    key, sep, dist = text.partition("=")
    if not sep:
        raise ValueError(f"--vary expects KEY=DIST, got {text!r}")
    try:
        key, _ = parse_override(f"{key}=0")
    except ValueError:
        raise ValueError(
            f"--vary {text}: KEY must be a scenario field's dotted path (q0[2] for a list's entry)"
        ) from None
    return key, parse_distribution(dist, f"--vary {text}")


@dataclass(frozen=True)
class Case:
    """One sampled case: its index in the campaign, its scenario seed, its values."""

    index: int
    seed: int
    values: dict


def _stream(seed: int, *words: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, *words]))


def run_seed(campaign_seed: int, index: int) -> int:
    """The scenario seed of run ``index`` (0 … :data:`MAX_SEED`)."""
    return int(_stream(campaign_seed, index).integers(0, MAX_SEED, endpoint=True))


def sample_case(varies: dict[str, Distribution], campaign_seed: int, index: int) -> Case:
    """Case ``index`` of a campaign (module docstring for the streams)."""
    values = {
        key: dist.sample(_stream(campaign_seed, index, zlib.crc32(key.encode())), index)
        for key, dist in varies.items()
    }
    return Case(index, run_seed(campaign_seed, index), values)


def sample_cases(varies: dict[str, Distribution], runs: int, campaign_seed: int) -> list[Case]:
    """Cases 0 … ``runs`` − 1 of the campaign with seed ``campaign_seed``."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"--runs must be an integer >= 1, got {runs!r}")
    if isinstance(campaign_seed, bool) or not isinstance(campaign_seed, int) or campaign_seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {campaign_seed!r}")
    return [sample_case(varies, campaign_seed, i) for i in range(runs)]


def set_text(key: str, value) -> str:
    """The ``--set KEY=VALUE`` text of a sampled value, exact (a float by its ``repr``)."""
    if isinstance(value, bool):
        return f"{key}={'true' if value else 'false'}"
    if isinstance(value, float):
        text = repr(value)
        if "e" in text and "." not in text:  # 1e-05 is a string in YAML 1.1; 1.0e-05 is not
            text = text.replace("e", ".0e")
        return f"{key}={text}"
    return f"{key}={value}"
