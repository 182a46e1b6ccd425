"""What every wing stands on and no model knows: errors, declared scenario keys, random streams,
the exact ZOH and small-vector algebra, memory budgets, chunking and sharding, result records,
the persistent compile cache and the readiness statistics."""

from __future__ import annotations

from jdsmc.common._beside import Beside, StoppedError, beside
from jdsmc.common._budget import (
    CSV_BYTES_PER_VALUE,
    LANE_VALUES,
    PNG_BYTES,
    SIGNALS,
    available_memory,
    lanes_bytes,
    require_disk,
    require_memory,
    trajectory_bytes,
)
from jdsmc.common._cache import enable_compilation_cache, write_cache_entries_whole
from jdsmc.common._compile import FAST_FLAGS, RUN_MANY, compile_fast_if_asked, compiles_fast, hot, restore_xla_flags
from jdsmc.common._distributed import HEARTBEAT_S, initialize, is_main, process_count
from jdsmc.common._errors import TRACER_ERRORS, ConfigError, Interrupted, concrete, first_line, suggest
from jdsmc.common._plugins import ENV, load_entry_points, load_env_plugins, load_plugin, load_plugins, loaded_plugins
from jdsmc.common._probability import beta_quantile, check_level, clopper_pearson, percent, seeds_needed, upper_bound
from jdsmc.common._registry import Registry
from jdsmc.common._results import FrozenDict, FrozenList, Result, flattened, freeze, optional, thaw
from jdsmc.common._rng import (
    COUNTER,
    GENERATORS,
    MAX_COUNTER_SAMPLES,
    gaussian_counter,
    is_counter,
    root_key,
    threefry2x32_20,
)
from jdsmc.common._schema import (
    MISSING,
    Key,
    as_number,
    check_fields,
    check_number,
    check_value,
    key,
    markdown,
    nonneg,
    number,
    positive,
    real_array,
    table,
    validate,
)
from jdsmc.common._sharding import (
    LANES,
    gather_owned,
    map_chunks,
    per_device,
    round_up,
    seed_mesh,
    shard_seeds,
    to_host,
)
from jdsmc.common._zoh import EXPM_NORM_MAX, MAX_SQUARINGS, TAYLOR_DEGREE, dot, expm_bounded, expm_small, matvec, zoh

__all__ = ["ConfigError", "Interrupted", "concrete", "suggest", "TRACER_ERRORS", "first_line", "Key", "key", "table", "validate", "check_value", "check_fields", "as_number", "check_number", "real_array", "markdown", "positive", "nonneg", "number", "MISSING", "GENERATORS", "COUNTER", "root_key", "is_counter", "gaussian_counter", "threefry2x32_20", "MAX_COUNTER_SAMPLES", "dot", "matvec", "zoh", "expm_small", "expm_bounded", "TAYLOR_DEGREE", "MAX_SQUARINGS", "EXPM_NORM_MAX", "PNG_BYTES", "available_memory", "require_memory", "require_disk", "trajectory_bytes", "lanes_bytes", "LANE_VALUES", "SIGNALS", "CSV_BYTES_PER_VALUE", "seed_mesh", "shard_seeds", "to_host", "gather_owned", "per_device", "round_up", "map_chunks", "LANES", "initialize", "is_main", "process_count", "HEARTBEAT_S", "enable_compilation_cache", "write_cache_entries_whole", "FAST_FLAGS", "RUN_MANY", "hot", "compile_fast_if_asked", "compiles_fast", "restore_xla_flags", "beside", "Beside", "StoppedError", "Result", "optional", "flattened", "FrozenDict", "FrozenList", "freeze", "thaw", "percent", "beta_quantile", "clopper_pearson", "upper_bound", "seeds_needed", "check_level", "ENV", "load_plugin", "load_plugins", "load_env_plugins", "load_entry_points", "loaded_plugins", "Registry"]
