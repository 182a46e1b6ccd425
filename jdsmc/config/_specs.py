"""The tables of a scenario beside its plant and commands: ``[law]``, ``[montecarlo]``,
``[tuning]`` (the tuner's problem: objective, banks, restarts, margins), ``[sweep]``,
``[envelope]`` and ``[glide]``, each a frozen dataclass whose fields declare their TOML keys once
(:mod:`jdsmc.common`). :mod:`jdsmc.config` assembles them into a :class:`~jdsmc.config.Scenario`."""

from __future__ import annotations

import dataclasses

from jdsmc import laws
from jdsmc.common._errors import ConfigError
from jdsmc.common._rng import GENERATORS
from jdsmc.common._schema import key, nonneg, positive
from jdsmc.laws import INTEGRAL_MODES, OBSERVER_INPUTS, SWITCHING, Law

__all__ = ["LawSpec", "MonteCarloSpec", "TuningSpec", "check_banks", "SweepSpec", "EnvelopeSpec", "GlideSpec"]


# --- the tables of a scenario, each declared once (jdsmc.common) ---------------------------------


@dataclasses.dataclass(frozen=True)
class LawSpec:
    """Which law runs and its static settings: top-level ``law``, ``switching``, ``width`` and the
    ``[controller]`` table (options of the SMC laws with an observer, see :mod:`jdsmc.laws`)."""

    name: str = key("improved", kind="str", toml="law", allowed="a registered law (jdsmc.laws.names())")
    switching: str = key("sign", kind="str", choices=SWITCHING)
    width: float = positive(0.05, " (switching width, units of s)")
    # None: the law's own default (the SMC laws: "commanded", "always"; pid: "conditional")
    observer_input: str | None = key(
        None, kind="str", choices=OBSERVER_INPUTS, toml="controller.observer_input",
        allowed="`commanded` or `applied`; omitted: the law's own (`commanded`)",
    )
    integral: str | None = key(
        None, kind="str", choices=INTEGRAL_MODES, toml="controller.integral",
        allowed="`always` or `conditional`; omitted: the law's own (SMC laws `always`, pid `conditional`)",
    )

    def law(self) -> Law:
        law = laws.get(self.name)
        options = {k: getattr(self, k) for k in laws.OPTIONS if getattr(self, k) is not None}
        for k, v in options.items():
            if k not in law.options():
                raise law.lacks_option([k], f"controller.{k} = {v!r}: ")
        return law.replace(switching=self.switching, width=self.width, **options)


@dataclasses.dataclass(frozen=True)
class MonteCarloSpec:
    """The ``[montecarlo]`` section."""

    seeds: int = key(256, kind="int", allowed=">= 1", ok=lambda v: v >= 1)
    seed: int = key(0, kind="int", allowed="in [0, 2^63) (the root PRNG key)", ok=lambda v: 0 <= v < 2**63)
    chunk: int = key(1024, kind="int", allowed=">= 1", ok=lambda v: v >= 1)
    # of every random stream of the scenario (Monte Carlo, the tuner's banks, ...): jdsmc.common
    generator: str = key("threefry", kind="str", choices=GENERATORS,
                         allowed="threefry or counter: the Gaussian blocks' generator (counter: threefry in counter mode, faster; jdsmc.common._rng)")


def _int(default, allowed=">= 1", ok=lambda v: v >= 1):
    return key(default, kind="int", allowed=allowed, ok=ok)


@dataclasses.dataclass(frozen=True)
class TuningSpec:
    """The ``[tuning]`` section with its defaults."""

    steps: int = _int(150)
    lr: float = positive(0.2)
    train_seeds: int = _int(32)
    heldout_seeds: int = _int(256)
    seed: int = _int(0, "in [0, 2^63) (the root PRNG key)", lambda v: 0 <= v < 2**63)
    heldout_start: int = _int(
        1_000_000, ">= train_seeds, and heldout_start + heldout_seeds <= 2^32 (held-out seeds never overlap training ones)",
        lambda v: 0 <= v < 2**32,
    )
    chat_ref: float = positive(100.0, " deg/s (TV(u)/s that costs as much as w_track * 1)")
    tracking: str = key("ise", kind="str", choices=("ise", "iae"))
    w_track: float = nonneg(1.0)
    w_chat: float = nonneg(1.0)
    w_effort: float = nonneg(0.0)
    w_limit: float = nonneg(10.0)
    # "worst": minimax, the gradient tuner's loss is the maximum over a population of points of the
    # uncertainty set that an ascent refreshes (tuning/worst.py); over seed banks, the maximum
    aggregate: str = key("cvar", kind="str", choices=("mean", "cvar", "worst"))
    cvar_alpha: float = key(0.9, allowed="in [0, 1)", ok=lambda v: 0 <= v < 1)
    switching: str = key("tanh", kind="str", choices=("sat", "tanh", "frac"))
    width_start: float = positive(1.0)
    width_final: float = positive(1e-3, " (below eps T, so the smooth law approaches sign)")
    g_max: float = key(1.0, allowed="1 or 2 (upper end of the observer gain)", ok=lambda v: v in (1.0, 2.0))
    checkpoint_every: int = _int(10)
    clip_norm: float = positive(1.0)
    # forward-mode sensitivities (5 gains: cheaper than reverse); "rev": reverse mode, block-checkpointed
    grad_mode: str = key("fwd", kind="str", choices=("fwd", "rev"))
    # design model first (issue 32): the first floor(design_fraction x steps) steps descend with the design
    # model as the truth (the plant's linear stand-in, a ZOH step instead of the vehicle's RK4), the rest on the truth
    design_fraction: float = key(0.0, allowed="in [0, 1) (the share of the steps on the design model first; 0: every step on the truth)",
                                 ok=lambda v: 0 <= v < 1)
    # with design_fraction: only the best this many restarts on the validation bank (judged on the truth at
    # the switch, sign switching) go on to the steps on the truth; the others stop where the design model took them
    refine_restarts: int = _int(0, ">= 0 (with design_fraction: the restarts that go on to the truth, the best on the validation"
                                " bank at the switch; 0 or >= restarts: all)", lambda v: v >= 0)
    # restarts: tune this many initial parameter sets at once (the scenario's, then random ones),
    # keep the best on a validation bank disjoint from the training and held-out banks
    worst_points: int = _int(8, ">= 1 (minimax: ascended points of the uncertainty set, besides its vertices where it has <= 3 axes)")
    worst_every: int = _int(10, ">= 1 (minimax: steps between refreshes of the worst points)")
    worst_ascent_steps: int = _int(10, ">= 1 (minimax: ascent steps per refresh)")
    worst_seeds: int = _int(4, ">= 1, <= train_seeds (minimax: training seeds whose disturbance and noise each point's cost averages)")
    restarts: int = _int(8, ">= 1 (1: tune from the scenario's parameters only)")
    # random candidates (Latin hypercube in the search box) scored once on the training bank; the
    # best restarts - 1 of them are tuned beside the scenario's parameters (0: no scoring)
    restart_pool: int = _int(256, ">= 0", lambda v: v >= 0)
    # stability-margin goals (docs/model.md §14): a differentiable penalty on the design-model loop's
    # balanced disk margin whose guaranteed ranges give these gain and phase margins; off by default
    margin_gain_db: float | None = key(None, allowed="in (0, 40) dB (goal: gain margin both ways, via the disk margin; off by default)",
                                       ok=lambda v: 0 < v < 40)
    margin_phase_deg: float | None = key(None, allowed="in (0, 90) deg (goal: phase margin, via the disk margin; off by default)",
                                         ok=lambda v: 0 < v < 90)
    margin_weight: float = nonneg(10.0, " (weight of the margin goal's penalty (1 - alpha / alpha_goal)^2)")
    # the chance term (tuning/chance.py): a smoothed probability of violating the [[requirements]]
    w_chance: float = nonneg(0.0, " (weight of the smoothed probability of violating the requirements; 0: off)")
    chance_width: float = positive(0.1, " (the sigmoid's width, relative to each bound: max(|bound|, 1) x this)")
    # a user's own cost terms (tuning.CostTerm values, set from Python: tuning.with_terms); not a TOML key
    terms: tuple = dataclasses.field(default=(), compare=False)
    # gains scheduled on alpha (tuning/alpha_schedule.py): after the fixed tune, the fixed gains continued and a schedule of
    # this many knots over schedule_alpha_deg, read at the measured alpha (or where a scheduled design model is read)
    schedule_knots: int = _int(1, "in [1, 64] (the gains scheduled on alpha at this many knots after the fixed tune; 1: fixed gains only;"
                                  " the limit of --schedule-knots: each knot is a copy of the law's parameters in every program)",
                               lambda v: 1 <= v <= 64)
    schedule_alpha_deg: tuple = key((-20.0, 20.0), kind="floats", allowed="[min, max] deg from the design point's alpha*, min < max"
                                    " (the alpha schedule's end knots)", ok=lambda v: len(v) == 2 and v[0] < v[1])
    schedule_smoothness: float = nonneg(0.01, " (weight of the alpha schedule's mean squared knot-to-knot change of z)")
    validation_seeds: int = _int(64)
    validation_start: int = _int(
        500_000, "in [0, 2^32), its bank disjoint from the training and held-out ones (default: between them)", lambda v: 0 <= v < 2**32
    )

    def banks(self) -> dict[str, tuple[int, int]]:
        """The seed banks as ``name: (first, count)``: training, held-out, validation (restarts)."""
        return {
            "train": (0, self.train_seeds),
            "heldout": (self.heldout_start, self.heldout_seeds),
            "validation": (self.validation_start, self.validation_seeds),
        }


def check_banks(t: TuningSpec) -> None:
    """The training, held-out and validation banks are disjoint ranges of uint32 seed indices."""
    b = t.banks()
    for name, (first, n) in b.items():
        if first + n > 2**32:
            start = "heldout_start" if name == "heldout" else f"{name}_start"
            raise ConfigError(
                f"tuning.{start} = {first}: {start} + {name}_seeds must be <= 2^32"
                " (seed indices are uint32; larger ones would wrap onto the training seeds)"
            )
    used = [(name, first, n) for name, (first, n) in b.items() if name != "validation" or t.restarts > 1]
    for i, (a, fa, na) in enumerate(used):
        for c, fc, nc in used[i + 1 :]:
            if fa < fc + nc and fc < fa + na:
                raise ConfigError(
                    f"tuning: the {a} seeds [{fa}, {fa + na}) overlap the {c} seeds [{fc}, {fc + nc});"
                    " move one bank (tuning.heldout_start / tuning.validation_start) or use fewer seeds"
                )


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """The ``[sweep]`` table: one parameter of the law over a list of values (the paper's figures)."""

    gain: str = key(None, kind="str", allowed="a parameter of the law")
    values: tuple = key(None, kind="floats", allowed="a non-empty list of numbers", ok=lambda v: len(v) >= 1)


def _pair(v) -> bool:
    return len(v) == 2 and v[0] <= v[1]


@dataclasses.dataclass(frozen=True)
class EnvelopeSpec:
    """The ``[envelope]`` table (docs/model.md §11): the flight envelope, its training grid and held-out
    points, the controller's model (scheduled or fixed) and the gain schedule's knots."""

    h_km: tuple = key((30.0, 45.0), kind="floats", allowed="[min, max] km with min <= max, inside the standard atmosphere (-5 to 81 km)", ok=_pair)
    mach: tuple = key((5.0, 8.0), kind="floats", allowed="[min, max] with 0 < min <= max", ok=lambda v: _pair(v) and v[0] > 0)
    grid: tuple = key((4.0, 4.0), kind="floats", allowed="[points in h, points in M], and points in alpha* with alpha_deg: integers >= 1 (the training grid)",
                      ok=lambda v: len(v) in (2, 3) and all(float(n).is_integer() and n >= 1 for n in v))
    alpha_deg: tuple | None = key(None, kind="floats", ok=_pair,
                                  allowed="[min, max] deg with min <= max: the operating points' trim alpha*, a third axis (a plant with one:"
                                          " the missile); omitted: every point at the plant's own alpha*")
    heldout_points: int = _int(16, ">= 1 (drawn uniformly inside the box, never on the grid)")
    points_seed: int = _int(1, ">= 0 (the draw of the held-out points)", lambda v: v >= 0)
    scheduled_model: bool = key(True, kind="bool", allowed="true (the controller's model is the nominal plant at each point) or false (the scenario's design point)")
    knots: int = _int(4, ">= 1 (gain-schedule knots equally spaced in log Q; 1 = fixed gains)")
    smoothness: float = nonneg(0.01, " (weight of the schedule's mean squared knot-to-knot change of z)")


@dataclasses.dataclass(frozen=True)
class GlideSpec:
    """The ``[glide]`` table (docs/model.md §11): ``(h, M)`` moves on a straight line over the run; the true
    plant, the scheduled model and the scheduled gains follow it every step."""

    start: tuple = key((45.0, 8.0), kind="floats", allowed="[h km, Mach] at t = 0", ok=lambda v: len(v) == 2 and v[1] > 0)
    end: tuple = key((30.0, 5.0), kind="floats", allowed="[h km, Mach] at the end of the horizon", ok=lambda v: len(v) == 2 and v[1] > 0)
    q_noise: float = nonneg(0.0, " (relative standard deviation of the measured Q the schedule reads, per step)")
