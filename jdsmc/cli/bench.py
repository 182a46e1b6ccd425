"""``jdsmc bench``: throughput against NumPy / Numba baselines (``benchmarks/throughput.py`` of a
checkout); ``--suite gpu``: throughput, gradient and tune at GPU-sized batches (``benchmarks/suite.py``);
``--suite compile``: the main job's cold compile budget (``benchmarks/compile_budget.py``)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from jdsmc.common._errors import ConfigError

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    # its arguments go to benchmarks/throughput.py as they are (see main); --suite gpu: benchmarks/suite.py
    b = sub.add_parser("bench", help="throughput vs NumPy / Numba baselines (benchmarks/throughput.py of a checkout);"
                       " --suite gpu: throughput, gradient and tune at GPU-sized batches (benchmarks/suite.py)", add_help=False)
    b.set_defaults(run=run, rest=[])


def run(args) -> int:
    """Run benchmarks/throughput.py of the repository checkout this package was installed from."""
    root = Path(__file__).resolve().parents[2] / "benchmarks"
    if not (root / "throughput.py").exists():
        raise ConfigError("jdsmc bench runs benchmarks/throughput.py of a repository checkout; install with pip install -e . from one")
    sys.path.insert(0, str(root))
    rest = list(args.rest)
    for i, a in enumerate(rest):  # the results file is checked before the work, not after it
        target = rest[i + 1] if a == "--json" and i + 1 < len(rest) else (a.partition("=")[2] if a.startswith("--json=") else None)
        if target is not None and (Path(target).is_dir() or not os.access(Path(target).resolve().parent, os.W_OK)):
            raise ConfigError(f"bench --json {target}: must be a file path in a writable directory (it is a directory or not writable)")
    if rest[:1] == ["--suite"] or any(r.startswith("--suite=") for r in rest[:1]):
        name = rest[1] if rest[:1] == ["--suite"] and len(rest) > 1 else rest[0].partition("=")[2]
        if name not in ("gpu", "compile"):
            raise ConfigError(f"jdsmc bench --suite {name!r}: the suite is 'gpu' (throughput, gradient and tune at GPU-sized batches)"
                              " or 'compile' (the main job's cold compile budget)")
        rest = rest[2:] if rest[:1] == ["--suite"] else rest[1:]
        if name == "compile":
            import compile_budget

            return compile_budget.main(rest)
        import suite

        return suite.main(rest)
    import throughput

    return throughput.main(rest)
