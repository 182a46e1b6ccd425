"""Test configuration: float64 for reference comparisons, strict promotion to catch silent casts."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ["JDSMC_XLA_CACHE"] = ""  # tests never write a compilation cache into the home directory

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

from hypothesis import settings  # noqa: E402

# CI replays the same examples on every run (a failure there is reproducible and never flaky);
# locally each run draws new ones, so the fuzz suites keep exploring. Failures found locally are
# kept in .hypothesis/ and replayed first.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
