r"""The tail-controlled missile as a plant of the protocol (:mod:`jdsmc.plants`; physics in
:mod:`jdsmc.plants.missile`): ``[plant] kind = "missile"``.

Its design model is the short period at the trim ``(alpha*, M)`` (``jax.jacfwd`` of the same
derivative function its truth integrates); its truth integrates ``alpha``, ``q`` and Mach by RK4
between samples (:class:`MissileTruth`), Mach coasting (``mach_dynamics = true``, from ``mach0``)
or held; with ``truth = "linear"`` the truth is the design model's exact ZOH. Factors ``cma``,
``cmd``, ``cn``, ``p``; extra column ``mach``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.common._schema import Key
from jdsmc.plants._protocol import (
    ALPHA_MACH,
    COMMANDED_ALPHA,
    MEASURED_ALPHA,
    Factor,
    FlightCondition,
    FlightKnots,
    ModelKnots,
    Plant,
    check_outside,
    outside_key,
    rk4_held,
)
from jdsmc.plants._registry import register
from jdsmc.plants.missile import _aero as ms

__all__ = ["MissilePlant", "MissileTruth", "missile", "SUBSTEPS", "TRUTHS"]

#: RK4 steps per sample (tests/test_missile.py: one step at T = 5 ms stays within 1e-5 deg of DOP853
#: at rtol 1e-11 over a 15 deg step; the fastest mode, |lambda| ~ 13 rad/s at alpha = 20 deg, has
#: lambda T ~ 0.07).
SUBSTEPS = 1
TRUTHS = ("nonlinear", "linear")
#: The controller's design model: ``fixed`` (the short period at the design point), or scheduled on
#: the measured alpha (``alpha``) or the commanded alpha (``alpha_command``): the short period at
#: trims every :data:`MODEL_KNOT_STEP_DEG` of alpha* (:meth:`MissilePlant.model_schedule`); or on the
#: measured alpha and the truth's Mach (``alpha_mach``), also every :data:`MODEL_MACH_STEP` Mach.
DESIGN_MODELS = ("fixed", MEASURED_ALPHA, COMMANDED_ALPHA, ALPHA_MACH)  # named by the column(s) its table reads
#: alpha* between the knots of a design model scheduled on alpha, deg.
MODEL_KNOT_STEP_DEG = 2.5
#: Mach between the knots of a design model scheduled on alpha and Mach (``alpha_mach``).
MODEL_MACH_STEP = 0.25
#: Mach between the knots of a coasting missile's scheduled controller (:meth:`MissilePlant.flight`).
FLIGHT_KNOT_STEP = 0.1

KEYS = {
    "alpha_trim_deg": Key("float", f"in [-{ms.ALPHA_RANGE_DEG:g}, {ms.ALPHA_RANGE_DEG:g}] deg (the design point's alpha*)",
                          lambda v: abs(v) <= ms.ALPHA_RANGE_DEG, 0.0),
    "mach": Key("float", f"in [{ms.MACH_RANGE[0]:g}, {ms.MACH_RANGE[1]:g}] (the design point's Mach)",
                lambda v: ms.MACH_RANGE[0] <= v <= ms.MACH_RANGE[1], 3.0),
    "h_ft": Key("float", f"in [{ms.H_RANGE_FT[0]:g}, {ms.H_RANGE_FT[1]:g}] ft (altitude; default 20000)",
                lambda v: ms.H_RANGE_FT[0] <= v <= ms.H_RANGE_FT[1], ms.H_FT),
    "mach0": Key("float", f"in [{ms.MACH_RANGE[0]:g}, {ms.MACH_RANGE[1]:g}] (the truth's initial Mach; default: mach)",
                 lambda v: ms.MACH_RANGE[0] <= v <= ms.MACH_RANGE[1], None),
    "mach_dynamics": Key("bool", "true: the truth coasts (Mdot = K_a M^2 C_x); false: Mach held", None, False),
    "outside": outside_key(),
    "truth": Key("str", "", None, "nonlinear", TRUTHS),
    "substeps": Key("int", "in [1, 64] (RK4 steps per sample of the nonlinear truth)", lambda v: 1 <= v <= 64, SUBSTEPS),
    "design_model": Key("str", "the controller's model: the short period at the design point, or read at the measured or commanded alpha,"
                        " or at the measured alpha and Mach", None, "fixed", DESIGN_MODELS),
}


@register
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MissilePlant(Plant):
    """The missile at a design point: ``trim`` (:class:`jdsmc.plants.missile.Trim`), ``vehicle``
    (constants at the trim's altitude, and the factors of a sampled true missile), ``mach0`` the
    truth's initial Mach. Static: ``mach_dynamics``, ``truth``, ``substeps``."""

    kind = "missile"
    FACTORS = (
        Factor("cma", "the alpha part of C_m (static stability)"),
        Factor("cmd", "d_m, the fin's pitching effectiveness"),
        Factor("cn", "C_n, the normal force"),
        Factor("p", "the static pressure (an altitude error)"),
    )
    COLUMNS = (("mach", "-"),)
    SCHEDULING = ("mach", "alpha")
    ENVELOPE = (tuple(h * ms.FT / 1000 for h in ms.ENVELOPE_H_FT), ms.ENVELOPE_MACH)  # 10 000-30 000 ft, Mach 2-4
    ALPHA_AXIS = (-ms.ALPHA_RANGE_DEG, ms.ALPHA_RANGE_DEG)  # the fits' range; a trim beyond the fin limit is refused where asked for
    VALIDITY = f"|alpha| <= {ms.ALPHA_RANGE_DEG:g} deg and Mach in [{ms.MACH_RANGE[0]:g}, {ms.MACH_RANGE[1]:g}] (the aerodynamic fits)"

    trim: ms.Trim
    vehicle: ms.Missile
    mach0: jax.Array
    mach_dynamics: bool = dataclasses.field(default=False, metadata={"static": True})
    truth: str = dataclasses.field(default="nonlinear", metadata={"static": True})
    substeps: int = dataclasses.field(default=SUBSTEPS, metadata={"static": True})
    outside: str = dataclasses.field(default="flag", metadata={"static": True})
    design_model: str = dataclasses.field(default="fixed", metadata={"static": True})

    @classmethod
    def keys(cls):
        return dict(KEYS)

    @classmethod
    def from_table(cls, values):
        return missile(**values)

    def linearization(self):
        return ms.short_period(self.trim, self.vehicle)

    def truth_at(self, T, lag_tau=None, *, norm_bound=None):
        if self.truth == "linear":
            return super().truth_at(T, lag_tau, norm_bound=norm_bound)
        dtype = jnp.result_type(float)
        inv_tau = None if lag_tau is None else 1.0 / jnp.asarray(lag_tau, dtype)
        return MissileTruth(plant=self, T=jnp.asarray(T, dtype), inv_tau=inv_tau)

    @property
    def Q(self) -> float:
        """The dynamic pressure at the trim's Mach and altitude [Pa] (:meth:`flown_at`'s ``Q``):
        where a gain schedule in Q is read at the design point."""
        return float(0.7 * self.vehicle.P * float(np.asarray(self.trim.mach)) ** 2 * ms.PSF_TO_PA)  # as flown_at computes it

    def flown_at(self, h_km, mach, alpha_deg=None):
        """Trimmed at ``(alpha*, mach, h)`` with this plant's choices, Mach held: an operating point
        is a flight condition, the coast is a flight through them (``missile-flight``). ``alpha*`` is
        ``alpha_deg`` (an envelope over alpha*), else this plant's. ``Q = 0.7 P M^2``, ``V = M v_s``,
        both at ``h``. The point's loop runs in deviations from its own trim (its fin and pitch rate
        there, fed forward as an autopilot's trim table does). Refused with a design model scheduled
        on alpha (an envelope point keeps the one model of its trim)."""
        if self.design_model != "fixed":
            raise ConfigError(f"plant.design_model = {self.design_model!r}: the envelope's operating points and schedules keep the one"
                              " design model of each point's trim; set design_model = \"fixed\" for envelope maps, schedules and glides")
        alpha = float(self.trim.alpha) if alpha_deg is None else float(alpha_deg)
        plant = missile(alpha, mach, h_km * 1000 / ms.FT, mach_dynamics=False, truth=self.truth, substeps=self.substeps,
                        outside=self.outside, design_model=self.design_model)
        v = plant.vehicle
        return FlightCondition(plant=plant, Q=float(0.7 * v.P * mach**2 * ms.PSF_TO_PA), V=float(mach * v.v_s * ms.FT))

    def flown_at_many(self, h_km, mach, alpha_deg=None):
        """:meth:`flown_at` at many points at once (arrays (P,)), the same numbers: ``(plants, Q,
        V)``, the plants' leaves stacked along a leading axis P (float64), as
        :func:`jdsmc.plants.flight_points` stacks them; thousands of points in a second, where a
        point at a time takes some 25 ms (readiness over the envelope as a distribution). A point
        outside the fits, or whose trim needs more fin than the limit, is :meth:`flown_at`'s own
        :class:`ConfigError`."""
        h_km, mach = np.asarray(h_km, float), np.asarray(mach, float)
        alpha = np.full_like(h_km, float(self.trim.alpha)) if alpha_deg is None else np.asarray(alpha_deg, float)
        h_ft = h_km * 1000 / ms.FT
        inside = ((np.abs(alpha) <= ms.ALPHA_RANGE_DEG) & (mach >= ms.MACH_RANGE[0]) & (mach <= ms.MACH_RANGE[1])
                  & (h_ft >= ms.H_RANGE_FT[0]) & (h_ft <= ms.H_RANGE_FT[1]))
        if not np.all(inside) or self.design_model != "fixed":
            i = int(np.argmin(inside)) if not np.all(inside) else 0
            self.flown_at(h_km[i], mach[i], alpha_deg=None if alpha_deg is None else alpha[i])  # its own refusal
        trim, air = ms.trims(alpha, mach, h_ft)
        if np.any(np.abs(trim["delta"]) > ms.FIN_LIMIT_DEG):
            i = int(np.argmax(np.abs(trim["delta"]) > ms.FIN_LIMIT_DEG))
            self.flown_at(h_km[i], mach[i], alpha_deg=None if alpha_deg is None else alpha[i])
        dtype = jnp.result_type(float)
        f32 = lambda v: np.asarray(jnp.asarray(v, dtype), float)  # noqa: E731  (each leaf rounded as missile() rounds it)
        n = h_km.size
        vehicle = ms.NOMINAL.replace(**air)
        plants = MissilePlant(trim=ms.Trim(**{k: f32(v) for k, v in trim.items()}),
                              vehicle=jax.tree.map(lambda v: np.broadcast_to(f32(v), (n,)).copy(), vehicle), mach0=f32(mach),
                              mach_dynamics=False, truth=self.truth, substeps=self.substeps, outside=self.outside, design_model=self.design_model)
        # flown_at's Q and V: the working-precision air data times Python numbers, in its order
        P, v_s = jnp.asarray(air["P"], dtype), jnp.asarray(air["v_s"], dtype)
        Q = np.asarray(0.7 * P * jnp.asarray(mach**2, dtype) * ms.PSF_TO_PA, float)
        V = np.asarray(jnp.asarray(mach, dtype) * v_s * ms.FT, float)
        return plants, Q, V

    def flight(self):
        """Coasting (``mach_dynamics``) at ``alpha* = 0``: the table's knots every
        :data:`FLIGHT_KNOT_STEP` Mach over the fits' range, at this plant's altitude. Only there is
        the trim ``delta* = 0, q* = 0`` at every Mach, so that the loop's deviations are from one trim
        at every knot; a coast at another alpha*, or Mach held, has no flight to schedule along (nor
        a controller whose design model is scheduled on alpha)."""
        if not self.mach_dynamics or float(self.trim.alpha) != 0.0 or self.design_model != "fixed":
            return None
        lo, hi = ms.MACH_RANGE
        mach = np.linspace(lo, hi, int(round((hi - lo) / FLIGHT_KNOT_STEP)) + 1)
        return FlightKnots(column="mach", values=mach, h_km=np.full_like(mach, float(self.trim.h) * ms.FT / 1000), mach=mach)

    def model_schedule(self):
        """With ``design_model = "alpha"`` (or ``"alpha_command"``): the short period at the nominal
        missile's trims every :data:`MODEL_KNOT_STEP_DEG` of alpha* over the fits' +-20 deg, at the
        design point's Mach and altitude (Mach held: a coast reads it at the design Mach), each with
        its trim's offsets from the design point's (its fin and pitch rate: the law runs in
        deviations from the trim it reads). Knots whose trim needs more fin than the limit are left
        out (the table is clamped at its end knots)."""
        if self.design_model == "fixed":
            return None
        tr = self.trim
        a0, M, h = float(tr.alpha), float(tr.mach), float(tr.h)
        lo, hi = -ms.ALPHA_RANGE_DEG, ms.ALPHA_RANGE_DEG
        alphas = np.linspace(lo, hi, int(round((hi - lo) / MODEL_KNOT_STEP_DEG)) + 1)

        def trimmed(a, m):
            try:
                return missile(float(a), float(m), h, truth="nonlinear")
            except ConfigError:  # beyond the fin limit: this alpha* cannot be trimmed
                return None

        def offsets(p, a):
            return [a - a0, float(p.trim.q) - float(tr.q), float(p.trim.delta) - float(tr.delta)]

        if self.design_model != ALPHA_MACH:
            kept = [(a, p) for a in alphas if (p := trimmed(a, M)) is not None]
            return ModelKnots(column=self.design_model, values=np.asarray([a - a0 for a, _ in kept]), plants=tuple(p for _, p in kept),
                              trims=np.asarray([offsets(p, a) for a, p in kept]))
        m_lo, m_hi = ms.MACH_RANGE
        machs = np.linspace(m_lo, m_hi, int(round((m_hi - m_lo) / MODEL_MACH_STEP)) + 1)
        grid = [[trimmed(a, m) for m in machs] for a in alphas]
        plants, trims = [], []
        for a in alphas:
            for j in range(len(machs)):
                # beyond the fin limit (low Mach, large alpha): the trim nearest in alpha at that Mach
                k = min((k for k in range(len(alphas)) if grid[k][j] is not None), key=lambda k: abs(alphas[k] - a))
                plants.append(grid[k][j])
                trims.append(offsets(grid[k][j], alphas[k]))
        return ModelKnots(column=MEASURED_ALPHA, values=alphas - a0, plants=tuple(plants), trims=np.asarray(trims), column2="mach",
                          values2=machs)

    def perturbed(self, factors):
        v = self.vehicle
        return self.replace(vehicle=v.replace(**{f: jnp.asarray(getattr(v, f)) * factors[f] for f in ms.FACTORS}))

    def linear(self):
        return self.replace(truth="linear")


def missile(alpha_trim_deg: float = 0.0, mach: float = 3.0, h_ft: float = ms.H_FT, *, mach0: float | None = None,
            mach_dynamics: bool = False, truth: str = "nonlinear", substeps: int = SUBSTEPS, outside: str = "flag",
            design_model: str = "fixed") -> MissilePlant:
    """The nominal missile trimmed at ``(alpha_trim_deg, mach, h_ft)`` (:func:`jdsmc.plants.missile.trim`).

    Args:
        alpha_trim_deg: the design point's alpha*, deg.
        mach: the design point's Mach.
        h_ft: altitude, ft.
        mach0: the truth's initial Mach (default ``mach``).
        mach_dynamics: coast (Mach falls) or hold Mach.
        truth: ``nonlinear`` (RK4) or ``linear`` (the design model's ZOH).
        substeps: RK4 steps per sample.
        outside: what a run beyond the fits' range is (:data:`jdsmc.plants.OUTSIDE`).
        design_model: the controller's model (:data:`DESIGN_MODELS`).

    Returns:
        A :class:`MissilePlant`.

    Raises:
        ConfigError: an input outside the fits, a trim beyond the fin limit.
    """
    if truth not in TRUTHS:
        raise ConfigError(f"plant.truth = {truth!r}: must be one of {', '.join(TRUTHS)}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 64:
        raise ConfigError(f"plant.substeps = {substeps!r}: must be an integer in [1, 64] (RK4 steps per sample)")
    check_outside(outside)
    if design_model not in DESIGN_MODELS:
        raise ConfigError(f"plant.design_model = {design_model!r}: must be one of {', '.join(DESIGN_MODELS)}")
    if not isinstance(mach_dynamics, bool):
        raise ConfigError(f"plant.mach_dynamics = {mach_dynamics!r}: must be true or false")
    tr = ms.trim(alpha_trim_deg, mach, h_ft)
    m0 = mach if mach0 is None else ms._check("plant.mach0", mach0, *ms.MACH_RANGE, "", "the fits' Mach range")
    dtype = jnp.result_type(float)
    f = lambda a: jax.tree.map(lambda v: jnp.asarray(v, dtype), a)  # noqa: E731
    return MissilePlant(trim=f(tr), vehicle=f(ms.at_altitude(h_ft)), mach0=jnp.asarray(m0, dtype), mach_dynamics=mach_dynamics,
                        truth=truth, substeps=substeps, outside=outside, design_model=design_model)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MissileTruth:
    r"""The missile integrated between samples by RK4 with the fin held.

    State ``z = (alpha - alpha*, q - q*, M - mach0)`` in deg, deg/s and Mach (plus the fin's lag
    state in deg with an actuator lag): deviations, so that float32 keeps small increments. The fin
    reaching the airframe is ``delta* + u + d`` (``delta + d`` with a lag, the lag taken exactly at
    each stage as in :class:`jdsmc.plants.winged_cone.VehicleTruth`).
    """

    plant: MissilePlant
    T: jax.Array
    inv_tau: jax.Array | None

    @property
    def outside_diverges(self) -> bool:
        return self.plant.outside == "diverge"

    def inside(self, z: tuple):
        """Whether the state is inside the fits' range (:attr:`MissilePlant.VALIDITY`)."""
        p = self.plant
        mach = p.mach0 + z[2]
        return (jnp.abs(p.trim.alpha + z[0]) <= ms.ALPHA_RANGE_DEG) & (mach >= ms.MACH_RANGE[0]) & (mach <= ms.MACH_RANGE[1])

    def initial(self, x0) -> tuple:
        zero = jnp.zeros_like(x0[0])
        return (x0[0], x0[1], zero) + ((zero,) if self.inv_tau is not None else ())

    def _rhs(self, z: tuple, dfin) -> tuple:
        p, tr = self.plant, self.plant.trim
        x = jnp.stack([tr.alpha + z[0], tr.q + z[1], p.mach0 + z[2]])
        f = ms.derivatives(x, tr.delta + dfin, None, p.vehicle)
        return (f[0], f[1], f[2] if p.mach_dynamics else jnp.zeros_like(f[2]))

    def advance(self, z: tuple, u, d) -> tuple:
        return rk4_held(self._rhs, z, u, d, self.T / self.plant.substeps, self.plant.substeps, 3, self.inv_tau)

    def observe(self, z: tuple):
        return {"mach": self.plant.mach0 + z[2]}
