r"""The winged-cone vehicle as a plant of the protocol (:mod:`jdsmc.plants`; physics in
:mod:`jdsmc.plants.winged_cone`): ``[plant] kind = "winged-cone"``.

Its design model is the short-period linearisation at the trim of its flight condition; its truth
the five rigid-body states integrated by RK4 between samples (:class:`VehicleTruth`), or, with
``truth = "linear"``, that linearisation's exact ZOH. Factors: the seven of
:data:`jdsmc.plants.winged_cone.FACTORS`; extra columns: ``V``, ``gamma``, ``h``.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.common._schema import Key
from jdsmc.plants._protocol import Factor, FlightCondition, Plant, check_outside, outside_key, rk4_held
from jdsmc.plants._registry import register
from jdsmc.plants.winged_cone import _aero as wc

__all__ = ["WingedCone", "VehicleTruth", "winged_cone", "vehicle_truth", "SUBSTEPS", "TRUTHS"]

#: RK4 steps per sample of the vehicle truth (docs/model.md: at T = 5 ms, one step keeps alpha
#: within 2e-9 deg of a tight-tolerance solver over 10 s on the pull-up; tests/test_winged_cone.py
#: checks 1e-6 deg. Two steps cost 3.7x one in the Monte Carlo, not 2x, so one it is).
SUBSTEPS = 1
#: What a winged-cone plant's truth may be: the vehicle itself, or its short-period linearisation.
TRUTHS = ("nonlinear", "linear")
_DEG = 180.0 / math.pi
_RAD = math.pi / 180.0

#: The ``[plant]`` keys of ``kind = "winged-cone"`` (docs/model.md, "The winged-cone vehicle").
KEYS = {
    "V_fps": Key("float", "> 0 ft/s (the flight condition's airspeed; default 15060, Mach 15)", lambda v: v > 0, 15060.0),
    "h_ft": Key("float", "in [0, 300000] ft (the flight condition's altitude; default 110000)", lambda v: 0 <= v <= 300000, 110000.0),
    "truth": Key("str", "", None, "nonlinear", TRUTHS),
    "substeps": Key("int", "in [1, 64] (RK4 steps per sample of the nonlinear truth)", lambda v: 1 <= v <= 64, SUBSTEPS),
    "outside": outside_key(),
}
#: The curve fits' range (docs/model.md: valid for |alpha| <= 10 deg).
ALPHA_VALID_DEG = 10.0

_FACTOR_DOCS = {
    "cma": "C_M(alpha), the pitching moment's alpha part",
    "cmw": "C_M(q), the pitch damping",
    "cmd": "C_M(delta_e), the elevator effectiveness",
    "cl": "C_L, the lift coefficient",
    "cd": "C_D, the drag coefficient",
    "rho": "the air density",
    "iyy": "I_yy, the pitch inertia",
}


@register
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class WingedCone(Plant):
    """The winged-cone vehicle as a plant a scenario names (``[plant] kind = "winged-cone"``).

    ``trim`` is the flight condition's trim (solved once, in float64, by :func:`winged_cone`);
    ``vehicle`` the constants and uncertainty factors (a true vehicle of the uncertainty set has
    factors != 1, at the same nominal trim inputs, so it starts off equilibrium: that is model
    error the loop must absorb). ``A`` and ``B`` are the short-period linearisation of ``vehicle``
    at ``trim`` (:func:`jdsmc.plants.winged_cone.short_period`): the design model for the
    nominal vehicle, and the truth itself when ``truth = "linear"``. ``substeps``: RK4 steps per
    sample of the nonlinear truth.
    """

    kind = "winged-cone"
    FACTORS = tuple(Factor(f, _FACTOR_DOCS[f]) for f in wc.FACTORS)
    COLUMNS = (("V", "ft/s"), ("gamma", "deg"), ("h", "ft"))
    SCHEDULING = ("V", "h")
    ENVELOPE = (tuple(h * wc.FT / 1000 for h in wc.ENVELOPE_H_FT), wc.ENVELOPE_MACH)  # 100 000-120 000 ft, Mach 12-16
    VALIDITY = f"|alpha| <= {ALPHA_VALID_DEG:g} deg (the aerodynamic curve fits)"

    trim: wc.Trim
    vehicle: wc.Vehicle = wc.NOMINAL
    truth: str = dataclasses.field(default="nonlinear", metadata={"static": True})
    substeps: int = dataclasses.field(default=SUBSTEPS, metadata={"static": True})
    outside: str = dataclasses.field(default="flag", metadata={"static": True})

    @property
    def Q(self) -> float:
        """The dynamic pressure of the trim's flight condition [Pa] (:meth:`flown_at`'s ``Q``): where
        a gain schedule in Q is read at the design point."""
        return float(wc.dynamic_pressure_psf(float(np.asarray(self.trim.V)), float(np.asarray(self.trim.h))) * wc.PSF_TO_PA)

    @property
    def A(self) -> jax.Array:
        return wc.short_period(self.trim, self.vehicle)[0]

    @property
    def B(self) -> jax.Array:
        return wc.short_period(self.trim, self.vehicle)[1]

    @classmethod
    def keys(cls):
        return dict(KEYS)

    @classmethod
    def from_table(cls, values):
        return winged_cone(**values)

    def linearization(self):
        return wc.short_period(self.trim, self.vehicle)

    def truth_at(self, T, lag_tau=None, *, norm_bound=None):
        if self.truth == "linear":
            return super().truth_at(T, lag_tau, norm_bound=norm_bound)
        return vehicle_truth(self, T, lag_tau)

    def flown_at(self, h_km, mach):
        """Level trim at ``h`` and ``V = M a(h)`` (the ICAO speed of sound) with this plant's choices:
        its flight condition over ``(V, h)``. ``Q = 0.5 rho(h) V^2`` with the model's own atmosphere."""
        h_ft = float(h_km) * 1000 / wc.FT
        V = float(mach) * wc.speed_of_sound_fps(h_ft)
        plant = winged_cone(V, h_ft, truth=self.truth, substeps=self.substeps, outside=self.outside)
        return FlightCondition(plant=plant, Q=float(wc.dynamic_pressure_psf(V, h_ft) * wc.PSF_TO_PA), V=V * wc.FT)

    def perturbed(self, factors):
        veh = self.vehicle
        return self.replace(vehicle=veh.replace(**{a: jnp.asarray(getattr(veh, a)) * factors[a] for a in wc.FACTORS}))

    def linear(self):
        return self.replace(truth="linear")


def winged_cone(V_fps: float = wc.V_FPS, h_ft: float = wc.H_FT, *, truth: str = "nonlinear", substeps: int = SUBSTEPS,
                outside: str = "flag") -> WingedCone:
    """The nominal winged-cone plant trimmed at ``(V_fps, h_ft)`` (:func:`~jdsmc.plants.winged_cone.trim`);
    ``outside``: what a run beyond the fits' range is (:data:`jdsmc.plants.OUTSIDE`)."""
    if truth not in TRUTHS:
        raise ConfigError(f"plant.truth = {truth!r}: must be one of {', '.join(TRUTHS)}")
    check_outside(outside)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 64:
        raise ConfigError(f"plant.substeps = {substeps!r}: must be an integer in [1, 64] (RK4 steps per sample)")
    tr = wc.trim(V_fps, h_ft)
    dtype = jnp.result_type(float)
    tr = jax.tree.map(lambda a: jnp.asarray(a, dtype), tr)
    return WingedCone(trim=tr, vehicle=jax.tree.map(lambda a: jnp.asarray(a, dtype), wc.NOMINAL), truth=truth, substeps=substeps,
                      outside=outside)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class VehicleTruth:
    r"""A nonlinear vehicle integrated between samples by RK4 with the elevator held.

    The state is kept in deviations from trim, ``z = (alpha - alpha*, q, V - V*, gamma, h - h*)``
    in deg, deg/s, ft/s, deg, ft (plus the actuator's deflection ``delta`` in deg with a lag): in
    float32 an increment ``Vdot T / substeps`` (about 1e-4 ft/s) is below the resolution of
    ``V = 15 060`` ft/s and would vanish, and the same holds for ``h``; as deviations they are
    kept. The right-hand side is ``f(X* + dz) - f0`` with ``f0 = f_nominal(X*)``: zero in exact
    arithmetic at the trim, and subtracting it makes the trim an exact equilibrium of the nominal
    vehicle in float32 too (a float32 residual of order 1e-10 would otherwise act as a tiny
    constant disturbance). The elevator reaching the vehicle is ``delta_e* + (u + d)``
    (``delta + d`` with a lag), in rad inside the fits.
    """

    vehicle: wc.Vehicle
    trim: wc.Trim
    f0: jax.Array  # (5,) the nominal vehicle's derivative at trim in working precision
    T: jax.Array
    inv_tau: jax.Array | None  # 1 / actuator lag [1/s], None: no lag
    substeps: int = dataclasses.field(default=SUBSTEPS, metadata={"static": True})
    outside_diverges: bool = dataclasses.field(default=False, metadata={"static": True})

    def inside(self, z: tuple):
        """Whether the state is inside the curve fits' range (:attr:`WingedCone.VALIDITY`)."""
        return jnp.abs(self.trim.alpha * _DEG + z[0]) <= ALPHA_VALID_DEG

    def initial(self, x0) -> tuple:
        zero = jnp.zeros_like(x0[0])
        return (x0[0], x0[1], zero, zero, zero) + ((zero,) if self.inv_tau is not None else ())

    def _rhs(self, z: tuple, de) -> tuple:
        """``dz/dt`` of the five vehicle states under the elevator deviation ``de`` (deg, ``d`` included)."""
        tr = self.trim
        X = jnp.stack([tr.V + z[2], z[3] * _RAD, tr.h + z[4], tr.alpha + z[0] * _RAD, z[1] * _RAD])
        f = wc.derivatives(X, tr.delta_e + de * _RAD, tr.beta, self.vehicle) - self.f0
        return (f[3] * _DEG, f[4] * _DEG, f[0], f[1] * _DEG, f[2])

    def advance(self, z: tuple, u, d) -> tuple:
        """One sample by ``substeps`` classical RK4 steps with the command held (:func:`jdsmc.plants.rk4_held`;
        an actuator lag taken exactly)."""
        return rk4_held(self._rhs, z, u, d, self.T / self.substeps, self.substeps, 5, self.inv_tau)

    def observe(self, z: tuple):
        """Absolute ``V`` (ft/s), ``gamma`` (deg), ``h`` (ft)."""
        return {"V": self.trim.V + z[2], "gamma": z[3], "h": self.trim.h + z[4]}


def vehicle_truth(plant: WingedCone, T, lag_tau=None) -> VehicleTruth:
    """The nonlinear truth of ``plant`` sampled at ``T`` (with a first-order actuator lag ``lag_tau``)."""
    tr, veh = plant.trim, plant.vehicle
    nominal = veh.replace(**{f: jnp.ones_like(jnp.asarray(getattr(veh, f))) for f in wc.FACTORS})
    f0 = wc.derivatives(tr.X, tr.delta_e, tr.beta, nominal)
    dtype = f0.dtype
    inv_tau = None if lag_tau is None else 1.0 / jnp.asarray(lag_tau, dtype)
    return VehicleTruth(vehicle=veh, trim=tr, f0=f0, T=jnp.asarray(T, dtype), inv_tau=inv_tau, substeps=plant.substeps,
                        outside_diverges=plant.outside == "diverge")


