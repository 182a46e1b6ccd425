"""The exported C's public names under a prefix (docs/export.md, "Two controllers in one program").

Every public identifier of the export starts with ``jdsmc_`` (``jdsmc_state``, ``jdsmc_real``,
``jdsmc_init``, ``jdsmc_step``, ``jdsmc_step_scheduled``, ``jdsmc_applied``, ``jdsmc_held``) and two
macros with ``JDSMC_`` (the include guard ``JDSMC_CONTROLLER_H`` and ``JDSMC_SCHEDULED``); the
private ones are ``static`` and start with ``jd_`` / ``JD_``. A prefix ``p`` renames the public ones
to ``p_...`` / ``P_...`` and the files to ``p_controller.h`` / ``p_controller.c``, so that two
exported controllers link into one program. ``-DJDSMC_DOUBLE`` stays the one build switch.
"""

from __future__ import annotations

import re

from jdsmc.common._errors import ConfigError

__all__ = ["PREFIX", "check_prefix", "c_files", "prefixed"]

#: The default prefix: the names docs/design.md's contract gives.
PREFIX = "jdsmc"
_IDENT = re.compile(r"[a-z][a-z0-9_]{0,31}")


def check_prefix(prefix) -> str:
    """``prefix`` if it can name C identifiers here, else one :class:`ConfigError` with the rule."""
    if not isinstance(prefix, str) or not _IDENT.fullmatch(prefix) or prefix == "jd" or prefix.startswith("jd_") or prefix.endswith("_"):
        raise ConfigError(f"export: prefix = {prefix!r}: must be a lower-case C identifier of 1-32 characters (a-z, 0-9, _; starting"
                          " with a letter, not ending in _), other than 'jd' and 'jd_...' (the export's private names)")
    return prefix


def c_files(prefix: str = PREFIX) -> tuple[str, str]:
    """The header's and the source's file names under ``prefix``."""
    return f"{prefix}_controller.h", f"{prefix}_controller.c"


def prefixed(text: str, prefix: str = PREFIX) -> str:
    """``text`` (the header, the source or the harness) with its public names under ``prefix``."""
    if prefix == PREFIX:
        return text
    text = re.sub(r"\bjdsmc_", f"{prefix}_", text)
    return re.sub(r"\bJDSMC_(CONTROLLER_H|SCHEDULED)\b", lambda m: f"{prefix.upper()}_{m.group(1)}", text)
