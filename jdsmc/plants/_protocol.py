r"""The plant protocol (docs/add-a-vehicle.md): what every plant declares, and the linear truth.

A *plant* is one value: a frozen dataclass pytree (its numbers are traced leaves, so one can
``vmap`` over plant samples and differentiate with respect to them) subclassing :class:`Plant`,
the way a diffrax solver subclasses ``AbstractSolver``: the class declares, once,

* ``kind``: its name in the registry (:func:`jdsmc.plants.get`) and in a scenario's
  ``[plant] kind = ...``; ``""`` for a plant no scenario names (:class:`~jdsmc.DiscretePlant`);
* ``FACTORS``: the uncertainty factors it accepts (:class:`Factor`: name and meaning), in the order
  of a plant point ``u`` in ``[-1, 1]^n``; a scenario's ``[uncertainty] name = p`` draws
  ``1 + p u`` on each (:meth:`Plant.perturbed` applies them);
* its ``[plant]`` keys: :meth:`Plant.keys` (by default the :func:`jdsmc.common.key` declarations of
  its dataclass fields), read by :meth:`Plant.from_table`; the schema validates and documents them;
* ``COLUMNS``: the extra per-step outputs of its truth (``(name, unit)``; ``truth.observe(z)``
  returns ``{name: value}``), which trajectories (``Trajectory.columns``), CSV files and plots carry;
* ``SCHEDULING``: the variables a gain schedule over its operating points may use;
* ``ENVELOPE``: the default flight-condition box ``((h_min, h_max) km, (M_min, M_max))`` of
  ``jdsmc envelope``, where the plant can be flown at other conditions (:meth:`Plant.flown_at`);
  ``None`` where it cannot (the envelope refuses it);
* ``ALPHA_AXIS``: the range ``(min, max)`` deg of trim angles of attack alpha* at which
  :meth:`Plant.flown_at` can trim it (``flown_at(h_km, mach, alpha_deg=...)``): a third axis of
  the envelope's operating points (the missile); ``None`` (the default) where the operating point
  has no alpha* to choose (the pitch plant; the winged-cone, whose level trim fixes its alpha).

and provides, per value, the plant flown at another flight condition (:meth:`Plant.flown_at`:
the envelope's operating points, from the vehicle's own trims), the conditions its truth flies
through by itself (:meth:`Plant.flight`: where a scheduled controller's table is read in the run), its design model at its operating point (:meth:`Plant.linearization`:
continuous ``A, B`` in degrees, or :meth:`Plant.design` for a discrete pair), its truth
(:meth:`Plant.truth_at`: the ``initial / advance / observe`` interface of :mod:`jdsmc.plants`), the
perturbed plant of a sampled factor set, and a linear stand-in for the margins
(:meth:`Plant.linear`). A trim, where a vehicle has one, belongs to its own module
(:mod:`jdsmc.vehicles`).

Nothing outside a plant's own module asks which class a plant is: everything downstream
(simulate, Monte Carlo, the tuner, worst case, margins, compare) goes through these members.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp

from jdsmc.common._errors import ConfigError, suggest
from jdsmc.common._schema import Key, table
from jdsmc.common._zoh import matvec, zoh

__all__ = ["Plant", "Factor", "FlightCondition", "FlightKnots", "TruePlant", "linear_truth", "rk4_held", "HALF_WIDTH", "no_envelope", "no_alpha_axis", "ModelKnots", "check_factors", "MEASURED_ALPHA", "COMMANDED_ALPHA", "ALPHA_MACH", "OUTSIDE", "check_outside", "outside_note", "outside_key", "has_lag_model"]

#: The column of a table read at the controller's measured alpha (deviation from the loop's trim).
MEASURED_ALPHA = "alpha"
#: The column of a table read at the commanded alpha ``r``.
COMMANDED_ALPHA = "alpha_command"
#: A design model over the measured alpha and the truth's Mach (the missile's ``design_model``).
ALPHA_MACH = "alpha_mach"


#: What a factor's half-width allows (the ``[uncertainty]`` key of every factor).
HALF_WIDTH = "in [0, 1) (relative half-width p: factor U(1 - p, 1 + p) per seed)"


#: What a run does when its truth leaves the range where the plant's model holds
#: (:attr:`Plant.VALIDITY`): ``flag`` it (``frac_outside`` > 0 in its metrics, ``n_outside`` in
#: summaries, a line on screen), or count it as ``diverge`` d from that step on.
OUTSIDE = ("flag", "diverge")


def check_outside(v) -> None:
    if v not in OUTSIDE:
        raise ConfigError(f"plant.outside = {v!r}: must be one of {', '.join(OUTSIDE)} (what a run beyond the model's validity range is)")


def outside_note(plant, labels) -> str | None:
    """The screen line for runs (``labels``: which) that left ``plant``'s validity range, or ``None``."""
    if not labels:
        return None
    return (f"note: {', '.join(labels)} left the range where the {type(plant).kind} model holds ({type(plant).VALIDITY}):"
            " those results are extrapolated; [plant] outside = \"diverge\" counts such runs as diverged")


def outside_key() -> Key:
    """The ``[plant] outside`` key of a plant with a validity range."""
    return Key("str", "what a run that leaves the model's validity range is: flagged, or counted as diverged", None, "flag", OUTSIDE)


class Factor(NamedTuple):
    """One uncertainty factor of a plant: its ``[uncertainty]`` key and what it multiplies."""

    name: str
    doc: str

    def key(self) -> Key:
        """The scenario key of this factor's half-width."""
        return Key("float", f"{HALF_WIDTH}: {self.doc}", lambda v: 0 <= v < 1, 0.0)


def no_envelope(plant_cls: type) -> ConfigError:
    """The one refusal of the envelope for a plant kind that declares no ``ENVELOPE``."""
    k = plant_cls.kind
    return ConfigError(f"plant kind {k!r} cannot be flown at other flight conditions (kind {k!r} declares no ENVELOPE, no Plant.flown_at):"
                       " the envelope needs a plant that does, e.g. kind = \"pitch\" or \"missile\" (or remove [envelope])")


def no_alpha_axis(plant_cls: type) -> ConfigError:
    """The one refusal of operating points at a chosen alpha* for a plant kind without ``ALPHA_AXIS``."""
    k = plant_cls.kind
    return ConfigError(f"plant kind {k!r} has no trim angle of attack to choose at an operating point (it declares no ALPHA_AXIS):"
                       " remove envelope.alpha_deg (and the grid's third count), or use a plant that has one (kind = \"missile\")")


class FlightCondition(NamedTuple):
    """A plant flown at a flight condition (:meth:`Plant.flown_at`): the nominal plant there (trimmed
    where it has a trim), its dynamic pressure ``Q`` (Pa: what a gain schedule reads) and its
    airspeed ``V`` (m/s)."""

    plant: Any
    Q: float
    V: float


class FlightKnots(NamedTuple):
    """Where a truth that flies by itself goes (:meth:`Plant.flight`): the truth's ``column``
    (one of ``COLUMNS``) that a scheduled controller reads at every step, its knots ``values`` (K,)
    ascending, and the flight condition ``(h_km, mach)`` (each (K,)) of each knot, where the plant is
    flown (:meth:`Plant.flown_at`) to build the controller's table (:mod:`jdsmc.sim`)."""

    column: str
    values: Any
    h_km: Any
    mach: Any


class ModelKnots(NamedTuple):
    """A design model the controller reads at every step (:meth:`Plant.model_schedule`): the
    variable ``column`` it is read at (:data:`jdsmc.plants.MEASURED_ALPHA`,
    :data:`jdsmc.plants.COMMANDED_ALPHA`, or one of ``COLUMNS``), its knots ``values`` (K,)
    ascending in the loop's deviations, at each knot the nominal plant whose design model
    (:meth:`Plant.design`) the controller uses there, and that plant's trim as offsets ``trims``
    (K, 3) from the loop's own trim (alpha deg, q deg/s, fin deg). Over two variables: also
    ``column2`` and its knots ``values2`` (K2,); ``plants`` and ``trims`` then hold the K x K2 grid
    row-major (the second variable fastest)."""

    column: str
    values: Any
    plants: tuple
    trims: Any
    column2: str | None = None
    values2: Any = None


class TruePlant(NamedTuple):
    """The linear truth: ``z(k+1) = G z(k) + Fu u(k) + Fd d(k)``, ``x = z[:2]``.

    ``z`` is ``x`` (n = 2) or ``[x, delta]`` with actuator lag (n = 3). Inside the scan the
    matrices are tuples of scalars (:func:`jdsmc.sim.rollout`'s layout); the methods work on that.
    """

    G: jax.Array  # (n, n)
    Fu: jax.Array  # (n,)
    Fd: jax.Array  # (n,)

    def initial(self, x0) -> tuple:
        zero = jnp.zeros_like(x0[0])
        return (x0[0], x0[1]) + (zero,) * (len(self.Fu) - 2)

    def advance(self, z: tuple, u, d) -> tuple:
        return tuple(gz + fu * u + fd * d for gz, fu, fd in zip(matvec(self.G, z), self.Fu, self.Fd, strict=True))

    def observe(self, z: tuple):
        return None


def linear_truth(A, B, T, lag_tau=None, *, norm_bound: float | None = None) -> TruePlant:
    """The exact-ZOH truth of ``xdot = A x + B (u + d)`` at ``T``; with a first-order actuator lag
    ``lag_tau`` [s] its deflection is a third state (the augmented state's exact ZOH)."""
    A, B = jnp.asarray(A), jnp.asarray(B)
    if lag_tau is None:
        G, F = zoh(A, B[:, None], T, norm_bound=norm_bound)
        return TruePlant(G=G, Fu=F[:, 0], Fd=F[:, 0])
    inv_tau = 1.0 / jnp.asarray(lag_tau, dtype=A.dtype)
    Aa = jnp.zeros((3, 3), A.dtype).at[:2, :2].set(A).at[:2, 2].set(B).at[2, 2].set(-inv_tau)
    Ba = jnp.zeros((3, 2), A.dtype).at[2, 0].set(inv_tau).at[:2, 1].set(B)
    G, F = zoh(Aa, Ba, T, norm_bound=norm_bound)
    return TruePlant(G=G, Fu=F[:, 0], Fd=F[:, 1])


def rk4_held(rhs, z: tuple, u, d, h, substeps: int, n: int, inv_tau=None) -> tuple:
    """``substeps`` classical RK4 steps of ``h`` of the ``n`` integrated states ``z[:n]`` under
    ``rhs(x, fin) -> xdot`` (tuples), the fin deviation ``u + d`` held over the sample. With an
    actuator lag ``1/inv_tau`` the deflection ``z[n]`` is not an RK4 state: it is linear, so it is
    taken exactly at each stage's time, ``delta(t) = u + (delta(0) - u) exp(-t / tau)`` (a short
    lag, stiff for RK4 at this step, stays exact; the lag-free limit is ``delta = u``). Unrolled: a
    handful of substeps, fused into the scan body. What every vehicle truth shares."""
    x, lag = z[:n], inv_tau is not None

    def axpy(a, dz, z0):
        return tuple(zi + a * di for zi, di in zip(z0, dz, strict=True))

    for _ in range(substeps):
        if lag:
            d0 = z[n]
            fin = lambda t, d0=d0: u + (d0 - u) * jnp.exp(-t * inv_tau) + d  # noqa: E731
        else:
            fin = lambda t: u + d  # noqa: E731
        k1 = rhs(x, fin(0.0))
        k2 = rhs(axpy(h / 2, k1, x), fin(h / 2))
        k3 = rhs(axpy(h / 2, k2, x), fin(h / 2))
        k4 = rhs(axpy(h, k3, x), fin(h))
        x = tuple(xi + h / 6 * (a + 2 * b + 2 * c + e) for xi, a, b, c, e in zip(x, k1, k2, k3, k4, strict=True))
        z = x + ((u + (z[n] - u) * jnp.exp(-h * inv_tau)),) if lag else x
    return z


class Plant:
    """The base of every plant (module docstring). Subclasses are frozen registered dataclasses.

    A subclass must provide :meth:`linearization` (or override :meth:`design` and :meth:`truth_at`
    for a plant that is discrete only) and, if it declares ``FACTORS``, :meth:`perturbed`. The
    defaults make a continuous linear plant complete: its truth is the exact ZOH of its
    linearisation, and it is its own linear stand-in.
    """

    kind: ClassVar[str] = ""
    FACTORS: ClassVar[tuple[Factor, ...]] = ()
    COLUMNS: ClassVar[tuple[tuple[str, str], ...]] = ()
    #: Where the truth's model holds, in words ("" = everywhere, as for a linear plant). A plant with
    #: a range gives its truth ``inside(z) -> bool`` (checked at every step by the simulator) and a
    #: static ``outside_diverges`` (its ``[plant] outside`` choice, :data:`OUTSIDE`).
    VALIDITY: ClassVar[str] = ""
    SCHEDULING: ClassVar[tuple[str, ...]] = ()
    ENVELOPE: ClassVar[tuple[tuple[float, float], tuple[float, float]] | None] = None
    ALPHA_AXIS: ClassVar[tuple[float, float] | None] = None

    # --- declarations read by the scenario schema ----------------------------------------------

    @classmethod
    def keys(cls) -> dict[str, Key]:
        """The ``[plant]`` keys of this kind (``kind`` itself excluded)."""
        return table(cls)

    @classmethod
    def from_table(cls, values: Mapping[str, Any]) -> Plant:
        """The plant a scenario's ``[plant]`` table describes (its keys already validated)."""
        return cls(**values)

    @classmethod
    def factor_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in cls.FACTORS)

    # --- what a plant value provides -----------------------------------------------------------

    def linearization(self) -> tuple[jax.Array, jax.Array]:
        """The continuous design model at this plant's operating point: ``A`` (2, 2), ``B`` (2,),
        ``x = [angle deg, rate deg/s]``, input in deg."""
        raise NotImplementedError(f"{type(self).__name__} gives no continuous linearization; override design() and truth_at()")

    def design(self, T) -> tuple[jax.Array, jax.Array]:
        """The controller's discrete model ``(G, F)`` at sampling time ``T``: exact ZOH of
        :meth:`linearization`."""
        A, B = self.linearization()
        G, F = zoh(jnp.asarray(A), jnp.asarray(B)[:, None], T)
        return G, F[:, 0]

    def truth_at(self, T, lag_tau=None, *, norm_bound: float | None = None):
        """What the simulator integrates between samples of ``T`` s (with a first-order actuator lag
        ``lag_tau`` s, or none): an object with ``initial(x0)``, ``advance(z, u, d)`` and
        ``observe(z)`` (:mod:`jdsmc.plants`). Default: the linear exact-ZOH truth of
        :meth:`linearization`."""
        A, B = self.linearization()
        return linear_truth(A, B, T, lag_tau, norm_bound=norm_bound)

    def perturbed(self, factors: Mapping[str, jax.Array]) -> Plant:
        """This plant with each factor of ``FACTORS`` applied (``{name: 1 + p u}``, traceable)."""
        if not self.FACTORS:
            return self
        raise NotImplementedError(f"{type(self).__name__} declares FACTORS but no perturbed()")

    def flown_at(self, h_km: float, mach: float) -> FlightCondition:
        """This plant (its static choices and coefficients kept) flown at altitude ``h_km`` and Mach
        ``mach``, nominal, with its dynamic pressure and airspeed there: an operating point of the
        envelope (:mod:`jdsmc.analysis`). Concrete numbers in, a concrete plant out (called once
        per point, outside any trace); a condition outside the model's range is a
        :class:`ConfigError`. A plant with ``ENVELOPE = None`` does not provide it. A plant that
        declares ``ALPHA_AXIS`` takes a third argument, ``alpha_deg`` (the point's alpha*; ``None``:
        its own), and is trimmed there; the others are only ever called with two."""
        raise no_envelope(type(self))

    def flight(self) -> FlightKnots | None:
        """The flight conditions this plant's truth passes through by itself (the missile coasting:
        Mach falls), as the knots of a scheduled controller's table; ``None`` (the default) for a
        truth that stays at its operating point (a scheduled controller then reads its schedule once,
        at that point). Concrete numbers; a choice that cannot be scheduled along the flight is a
        :class:`ConfigError`."""
        return None

    def model_schedule(self) -> ModelKnots | None:
        """The design model scheduled on a variable the controller measures, as the knots of its
        table (:mod:`jdsmc.sim`; the missile's ``[plant] design_model = "alpha"``); ``None``
        (the default): the controller keeps the one design model of :meth:`design`. Concrete
        numbers, outside any trace."""
        return None

    def linear(self) -> Plant:
        """A plant whose truth is linear (a :class:`TruePlant`), for the frequency-domain margins:
        itself for a linear plant, the linearisation of a nonlinear vehicle."""
        return self

    def replace(self, **changes) -> Plant:
        return dataclasses.replace(self, **changes)


def has_lag_model(plant, T) -> bool:
    """Whether ``plant``'s truth takes a first-order actuator lag (:meth:`Plant.truth_at` with
    ``lag_tau``): a plant whose truth refuses one gets no lag margin and no ``[actuator] lag_tau``.

    Args:
        plant: the plant.
        T: the sampling time [s].

    Returns:
        ``True`` unless its ``truth_at(T, lag_tau)`` raises :class:`ConfigError`.
    """
    try:
        plant.truth_at(T, 0.02)
    except ConfigError:
        return False
    return True


def check_factors(plant_cls: type, table_: Mapping[str, Any], where: str = "uncertainty") -> None:
    """Refuse ``[uncertainty]`` factor keys that ``plant_cls`` does not declare, naming its own."""
    own = plant_cls.factor_names()
    for k in table_:
        if k not in own:
            raise ConfigError(
                f"{where}.{k}: not an uncertainty factor of plant kind {plant_cls.kind!r}{suggest(k, own)}; its factors are"
                f" {', '.join(own) or '(none)'} (plus lag_tau, rate_limit): remove it or change [plant] kind"
            )
