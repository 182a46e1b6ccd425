"""The worst case's result (:func:`tuning.worst_case`): typed records of the ascent, the grid and vertex
evaluations, the Monte Carlo and sampled checks beside them, the worst point and the cost slice through it."""

from __future__ import annotations

import dataclasses

from jdsmc.common import Result, optional

__all__ = ["WorstCase", "Ascent", "AscentBest", "Evaluations", "FoundPoint", "MonteCarloCheck", "SampledCheck", "WorstPoint", "CostSlice"]


@dataclasses.dataclass(frozen=True)
class FoundPoint(Result):
    """A point of the uncertainty set found by one search and its cost with ``sign`` (and, for the
    grid, the points per axis)."""

    cost: float
    point: dict  # {axis: value}
    per_axis: int | None = optional()


@dataclasses.dataclass(frozen=True)
class AscentBest(Result):
    """The ascent's best end: its point and its cost with ``sign`` and smoothed."""

    point: dict
    cost_sign: float
    cost_smooth: float


@dataclasses.dataclass(frozen=True)
class Ascent(Result):
    """The gradient ascent over the uncertainty set: its settings, every end's ``sign`` cost and the best end."""

    starts: int
    steps: int
    lr: float
    switching: str
    end_costs_sign: list
    best: AscentBest


@dataclasses.dataclass(frozen=True)
class Evaluations(Result):
    """Cost evaluations per search: ascent gradients, ``sign`` evaluations of its ends, the
    vertices and grid (where U has <= 3 axes) and the figure's slice."""

    ascent_gradients: int
    sign: int
    vertices: int | None = optional()
    grid: int | None = optional()
    figure: int | None = optional()


@dataclasses.dataclass(frozen=True)
class MonteCarloCheck(Result):
    """What the scenario's own Monte Carlo (its noise) says on ``seeds``: the maximum, CVaR and mean
    cost with ``sign``, and the divergences."""

    seeds: int
    max: float
    cvar: float
    cvar_alpha: float
    mean: float
    n_diverged: int
    noise: str


@dataclasses.dataclass(frozen=True)
class SampledCheck(Result):
    """What uniform samples of U (``points``, the ascent's fixed random parts) say: the maximum,
    CVaR and mean cost with ``sign``."""

    points: int
    max: float
    cvar: float
    mean: float
    noise: str


@dataclasses.dataclass(frozen=True)
class WorstPoint(Result):
    """The worst case: the highest ``sign`` cost among every point evaluated, its point (named and as
    ``v`` in [-1, 1]^dim), its smoothed cost, the search that found it and the metrics there."""

    point: dict
    v: list
    cost_sign: float
    cost_smooth: float
    found_by: str
    metrics: dict  # {command: {metric: mean}, "n_diverged": int}


@dataclasses.dataclass(frozen=True)
class CostSlice(Result):
    """The cost over the two most sensitive axes through the worst point (the figure)."""

    axes: list
    index: list
    v: list
    cost: list
    sensitivity: dict  # {axis: range of the cost along it}
    evaluations: int


@dataclasses.dataclass(frozen=True)
class WorstCase(Result):
    """:func:`worst_case`'s result; ``to_json()`` less ``paths``/``costs`` (and with
    ``ascent_paths``) is ``worst.json``. ``worst`` is the highest cost among every point evaluated
    with ``sign`` (``found_by``: ascent, vertex, grid or sampled); ``vertex_max``, ``grid_max`` and
    the ascent's comparison with it exist where the set has at most 3 axes."""

    scenario: str
    law: str
    params: dict
    uncertainty_set: dict
    random_parts: str
    ascent: Ascent
    evaluations: Evaluations
    vertex_max: FoundPoint | None = optional()
    grid_max: FoundPoint | None = optional()
    ascent_reached_grid_max: bool | None = optional()
    ascent_minus_grid_max_rel: float | None = optional()
    monte_carlo: MonteCarloCheck | None = None
    sampled: SampledCheck | None = None
    worst: WorstPoint | None = None
    slice: CostSlice | None = None
    sampling_misses_by_rel: float | None = None
    paths: list | None = None
    costs: list | None = None
    wall_s: float | None = optional()
