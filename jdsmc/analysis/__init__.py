"""The analyses built on the simulation core: Monte Carlo over seeds, the flight envelope, the glide,
frequency-domain margins and the paper's reproduction."""

from __future__ import annotations

from jdsmc.analysis._envelope import (
    FLIGHT_POINT,
    MAP_METRICS,
    EnvelopeMap,
    at_q,
    check_envelope_size,
    dispersed_metrics,
    dispersed_points,
    envelope_grid,
    envelope_monte_carlo,
    heldout_points,
    point_params,
    point_plants,
    scenario_at,
    training_points,
)
from jdsmc.analysis._experiment import (
    MAX_SEED,
    Experiment,
    experiment,
    point_loop,
    rollout_seed,
    rollout_seed_metrics,
    rollout_seed_sums,
    seed_draw,
    seed_indices,
    seed_inputs,
    seed_keys,
    seed_loop,
)
from jdsmc.analysis._glide import (
    Q_NOISE,
    GlidePath,
    GlideRuns,
    flies,
    glide_control,
    glide_loop,
    glide_monte_carlo,
    glide_path,
    glide_trajectories,
    zoh_bound,
)
from jdsmc.analysis._linear_loop import controller, loop_response, minimal_controller64
from jdsmc.analysis._margins import (
    MIL_GAIN_DB,
    MIL_PHASE_DEG,
    LinearLoop,
    Margins,
    alpha_for,
    design_loop,
    frequency_grid,
    linearize,
    paired_margins,
    sampled_margins,
    soft_disk_margin,
    stability_margins,
)
from jdsmc.analysis._montecarlo import (
    CommandRun,
    MonteCarloResult,
    batch_runs,
    check_monte_carlo,
    check_trajectories,
    monte_carlo,
    per_command,
    run_seed,
    seed_trajectories,
)
from jdsmc.analysis._reproduce import (
    FIGURES,
    claims,
    claims_markdown,
    claims_summary_markdown,
    figure_runs,
    surface_roots,
)
from jdsmc.analysis._segments import SegmentRuns, moves, rollout_seed_segments, segment_runs

__all__ = ["Experiment", "experiment", "seed_keys", "seed_indices", "seed_loop", "point_loop", "seed_inputs", "seed_draw", "rollout_seed", "rollout_seed_sums", "rollout_seed_metrics", "MAX_SEED", "batch_runs", "run_seed", "CommandRun", "seed_trajectories", "per_command", "monte_carlo", "check_monte_carlo", "check_trajectories", "MonteCarloResult", "scenario_at", "at_q", "dispersed_points", "dispersed_metrics", "FLIGHT_POINT", "check_envelope_size", "envelope_grid", "training_points", "heldout_points", "point_plants", "point_params", "envelope_monte_carlo", "EnvelopeMap", "MAP_METRICS", "GlidePath", "flies", "glide_path", "zoh_bound", "glide_control", "glide_loop", "glide_monte_carlo", "GlideRuns", "glide_trajectories", "Q_NOISE", "moves", "SegmentRuns", "segment_runs", "rollout_seed_segments", "LinearLoop", "Margins", "linearize", "stability_margins", "sampled_margins", "paired_margins", "soft_disk_margin", "design_loop", "alpha_for", "frequency_grid", "MIL_GAIN_DB", "MIL_PHASE_DEG", "controller", "minimal_controller64", "loop_response", "figure_runs", "claims", "claims_markdown", "claims_summary_markdown", "surface_roots", "FIGURES"]
