"""Nonlinear vehicles that serve as truth plants (:mod:`jdsmc.truth`)."""

from jdsmc.vehicles import winged_cone

__all__ = ["winged_cone"]
