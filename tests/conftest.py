"""Test configuration: float64 for reference comparisons, strict promotion to catch silent casts."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ["JDSMC_XLA_CACHE"] = ""  # tests never write a compilation cache into the home directory

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")
