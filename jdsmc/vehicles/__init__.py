"""The nonlinear vehicles' physics by their contract names (``../shared/DESIGN.md``):
``from jdsmc.vehicles import winged_cone as wc`` (``wc.trim``, ``wc.short_period``, ``wc.derivatives``)
and ``from jdsmc.vehicles import missile as ms``. Each vehicle lives in one place,
:mod:`jdsmc.plants.winged_cone` and :mod:`jdsmc.plants.missile` (its physics and its plant); this
package names the same modules, so ``import jdsmc.vehicles.missile`` works too."""

from __future__ import annotations

import sys

from jdsmc.plants import missile, winged_cone

__all__ = ["missile", "winged_cone"]

sys.modules[f"{__name__}.missile"] = missile
sys.modules[f"{__name__}.winged_cone"] = winged_cone
