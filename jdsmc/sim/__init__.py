"""The simulation core: actuator, disturbances, commands, the closed loop's ``lax.scan`` step, its
metrics, gain schedules and the tables a scheduled controller reads."""

from __future__ import annotations

from jdsmc.sim._actuator import LAG_MIN, Actuator, SensorNoise, actuate, actuator_at, actuator_point, sample_actuator
from jdsmc.sim._disturbance import (
    BLOCK,
    GAUSS_MARKOV,
    LINEAR_AXES,
    WHITE,
    Disturbance,
    Uncertainty,
    disturbance_block,
    normal_block,
    plant_at,
    plant_axes,
    plant_point,
    sample_disturbance,
    sample_plant,
)
from jdsmc.sim._loop import (
    Carry,
    Draw,
    LoopParams,
    StepInputs,
    StepOutput,
    Trajectory,
    Update,
    array_draw,
    closed_loop_step,
    loop_params,
    rollout,
    rollout_accumulate,
)
from jdsmc.sim._metrics import (
    METRICS,
    MetricSums,
    RunningSums,
    batch_metrics,
    rollout_sums,
    running_metrics,
    trajectory_metrics,
)
from jdsmc.sim._reference import (
    COMMANDS,
    LABEL,
    CommandSpec,
    Reference,
    check_command,
    from_arrays,
    make_command,
    prefilter,
    sine,
    step_command,
)
from jdsmc.sim._schedule import (
    LOG_Q,
    VARIABLES,
    GainSchedule,
    alpha_knots,
    checked,
    fixed_schedule,
    log_q_knots,
    schedule_at,
    schedule_from_json,
    schedule_json,
    schedule_params,
    smoothness,
)
from jdsmc.sim._segments import SEGMENT_METRICS, SegmentSums, segment_metrics, segment_starts, steady_counts
from jdsmc.sim._simulate import simulate
from jdsmc.sim._summary import MetricStats, Summary, cvar, summarize, tail_count
from jdsmc.sim._tabulated import (
    ALPHA_TABLE_SUBDIVISIONS,
    CoefTable,
    Flight,
    ModelTable,
    alpha_coef,
    flight_coef,
    flight_of,
    from_knot,
    model_coef,
    model_table_of,
    read,
    to_knot,
)

__all__ = ["Actuator", "SensorNoise", "actuate", "sample_actuator", "actuator_at", "actuator_point", "LAG_MIN", "Disturbance", "Uncertainty", "BLOCK", "normal_block", "disturbance_block", "sample_disturbance", "sample_plant", "plant_point", "plant_at", "plant_axes", "LINEAR_AXES", "WHITE", "GAUSS_MARKOV", "Reference", "CommandSpec", "sine", "step_command", "prefilter", "from_arrays", "make_command", "check_command", "COMMANDS", "LABEL", "Trajectory", "LoopParams", "Carry", "StepInputs", "StepOutput", "Draw", "Update", "array_draw", "rollout_accumulate", "closed_loop_step", "rollout", "loop_params", "simulate", "trajectory_metrics", "batch_metrics", "running_metrics", "MetricSums", "RunningSums", "rollout_sums", "METRICS", "SEGMENT_METRICS", "SegmentSums", "segment_metrics", "segment_starts", "steady_counts", "summarize", "Summary", "MetricStats", "cvar", "tail_count", "CoefTable", "Flight", "ModelTable", "ALPHA_TABLE_SUBDIVISIONS", "flight_of", "flight_coef", "model_table_of", "model_coef", "alpha_coef", "read", "to_knot", "from_knot", "GainSchedule", "LOG_Q", "VARIABLES", "log_q_knots", "alpha_knots", "fixed_schedule", "schedule_params", "schedule_at", "smoothness", "schedule_json", "schedule_from_json", "checked"]
