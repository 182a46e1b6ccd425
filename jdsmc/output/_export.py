r"""The tuned law as C99 (docs/export.md): a header, a source and golden vectors.

What is exported is exactly the step the simulator runs (:func:`jdsmc.sim.closed_loop_step`'s
law part and the flight software's limiter), in the same order of operations, so that a float32
build matches the JAX float32 step to a few ulps and a float64 build the JAX float64 step to
rounding:

* the law's step-invariant coefficients (``Law.prepare``: ``Ce``, ``Ce G``, ``1/CeF``, ``1 - qT``,
  ``eps T``, ...) are computed by JAX from the design model ``(G, F)`` and written as constants, once
  as JAX computes them in float32 and once in float64 (``-DJDSMC_DOUBLE`` picks); nothing is
  re-derived in C, so the C and the JAX step start from the same numbers;
* the step is written out per law (``improved``/``traditional``: eq. 4-10; ``power_rate``,
  ``super_twisting``; ``pid``) with the law's switching function and width and its options
  (``observer_input = "applied"``, ``integral = "conditional"``);
* where the scenario has an elevator limit or rate limit, the limiter of :func:`jdsmc.sim.actuate`
  (rate limit, then saturation) runs inside ``jdsmc_step``: its output is what the actuator must be
  sent (``jdsmc_applied``), and the law's next step reads it, as in the simulation.

``jdsmc_step`` returns the law's own output ``u`` (deg), the column ``u`` of ``golden.csv``.

A gain schedule (an envelope tune's ``gains.json``) exports ``jdsmc_step_scheduled(..., q_pa)``
instead: the knots are constants (in the law's unconstrained space, as :mod:`jdsmc.sim`
stores them), and every step interpolates them at the measured dynamic pressure, maps them through
the law's bijection and prepares the coefficients on the design model, as
:func:`jdsmc.sim.schedule_params` and ``Law.prepare`` do. The design model is the scenario's,
fixed: a scheduled design model needs the exact ZOH of the plant at each operating point, which
depends on the airspeed as well as on ``Q``, and is not exported (``CExport.design_model``).
A gain schedule in alpha (``jdsmc tune --schedule-knots``) keeps ``jdsmc_step``: the simulator's
table of the law's prepared coefficients (:func:`jdsmc.sim.alpha_coef`, computed by JAX in
each precision, :func:`alpha_tables`) is written as constants and read at the measured (or
commanded) alpha at every step, as :meth:`jdsmc.sim.CoefTable.at` reads it.

The golden vectors (:mod:`jdsmc.output`) are rounded as C99 rounds, so that the C replays them to
the last bit where the law has no transcendental function.
A user's own law has no C form: :func:`export_c` refuses it by name (its step is arbitrary JAX).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.common._results import Result
from jdsmc.output._c_names import PREFIX, c_files, check_prefix, prefixed
from jdsmc.output._c_step import pid_step_c, power_c, smc_step_c, switch_c
from jdsmc.output._export_schedule import alpha_table_c, c_literal, coef_fields, schedule_c, schedule_info
from jdsmc.output._golden import HARNESS_C, golden_runs, write_golden
from jdsmc.output._io import _run_of, write_text
from jdsmc.plants._linear import DiscretePlant, discretize
from jdsmc.plants._protocol import MEASURED_ALPHA
from jdsmc.sim._schedule import LOG_Q, GainSchedule
from jdsmc.sim._tabulated import alpha_coef

__all__ = ["export_c", "export_c_texts", "alpha_tables", "flat_coef", "CExport", "EXPORTABLE", "HEADER", "SOURCE", "GOLDEN", "GOLDEN32"]

#: The built-in laws with a C form.
EXPORTABLE = ("improved", "traditional", "power_rate", "super_twisting", "pid")
HEADER, SOURCE, GOLDEN, HARNESS = "jdsmc_controller.h", "jdsmc_controller.c", "golden.csv", "golden_check.c"
#: The same run in float32: what the float build is checked against (golden.csv is the float64 run).
GOLDEN32 = "golden_float32.csv"


@dataclasses.dataclass(frozen=True)
class CExport(Result):
    """What :func:`export_c` wrote: the files and the numbers they embed (``export.json``'s ``c``)."""

    law: str
    params: dict
    switching: str
    files: tuple[str, ...]
    golden_steps: int
    limiter: dict
    golden_rounding: str = ""  # how the golden runs were rounded (jdsmc.output)
    schedule: dict | None = None  # a scheduled export: its variable, knots and design model
    prefix: str = PREFIX  # the public C names' prefix (jdsmc.output._c_names)

    def _items(self):  # the fields, in order; the files as a JSON list
        return ((k, list(v) if k == "files" else v) for k, v in super()._items())


def _coefficients(law, params, model, dtype) -> dict[str, float]:
    """The law's prepared coefficients as JAX computes them in ``dtype``, flattened to named scalars."""
    f = lambda a: jax.tree.map(lambda v: jnp.asarray(v, dtype), a)  # noqa: E731
    run_law, p = law.runtime(params)
    run_law, p = run_law.replace(width=jnp.asarray(law.width, dtype)), f(p)

    m = DiscretePlant(G=jnp.asarray(model.G, dtype), F=jnp.asarray(model.F, dtype), T=jnp.asarray(model.T, dtype))
    out = flat_coef(law, run_law.prepare(p, m))
    out["width"] = jnp.asarray(law.width, dtype)
    out["T"] = jnp.asarray(model.T, dtype)
    return {k: float(np.asarray(v)) for k, v in out.items()}


def flat_coef(law, coef) -> dict:
    """The law's prepared coefficients ``coef`` (``Law.prepare``; any leading axes, as a table has)
    as the named fields of the C struct ``jd_coef`` (and the PID's ``T``)."""
    if law.name == "pid":
        return {"sb_Kp": coef.sb_Kp, "sb_Ki": coef.sb_Ki, "sb_Kd": coef.sb_Kd, "T": coef.T}
    out = {"Ce0": coef.Ce[..., 0], "Ce1": coef.Ce[..., 1], "CeG0": coef.CeG[..., 0], "CeG1": coef.CeG[..., 1], "inv_CeF": coef.inv_CeF,
           "c2T": coef.c2T, "g_over_CeF": coef.g_over_CeF, "CeF": coef.CeF}
    return out | {f"reach{i}": v for i, v in enumerate(coef.reach)}  # a tuple of the reaching law's constants


def _both(name: str, v64: float, v32: float) -> str:
    return f"#ifdef JDSMC_DOUBLE\n#define JD_{name} ({c_literal(v64, True)})\n#else\n#define JD_{name} ({c_literal(v32, False)})\n#endif"


def _constants(law, c32: dict, c64: dict, limiter: dict, fixed: bool) -> str:
    """The step's constants: width, T, the limiter and, for fixed gains, the coefficient struct."""
    rows = [_both(k, c64[k], c32[k]) for k in ("width", "T")]
    rows.append(f"#define JD_LIMITER {1 if limiter else 0}")
    for name in ("limit", "rate_limit"):
        v = limiter.get(name)
        rows.append(f"#define JD_HAS_{name.upper()} {0 if v is None else 1}")
        if v is not None:
            rows.append(_both(name, v, v))
    fields = coef_fields(law)
    rows.append("\n/* the law's step-invariant coefficients (Law.prepare) */\ntypedef struct { jdsmc_real " + ", ".join(fields) + "; } jd_coef;")
    if fixed:
        rows.append("#ifdef JDSMC_DOUBLE")
        rows.append("static const jd_coef JD_COEF = {" + ", ".join(c_literal(c64.get(f, 0.0), True) for f in fields) + "};")
        rows.append("#else")
        rows.append("static const jd_coef JD_COEF = {" + ", ".join(c_literal(c32.get(f, 0.0), False) for f in fields) + "};")
        rows.append("#endif")
    return "\n".join(rows)


def header(law, params, schedule=None) -> str:
    sched = schedule is not None and schedule.variable == LOG_Q
    if sched:
        what = f"Gain schedule: {schedule.knots} knots in ln Q; parameters at the knots in gains.json"
    elif schedule is not None:
        at = "the measured alpha" if schedule.variable == MEASURED_ALPHA else "the commanded alpha r"
        what = (f"Gain schedule: {schedule.knots} knots in alpha, read at {at} at every step from a table of the law's\n"
                f" * coefficients (jdsmc.sim._tabulated.alpha_coef); parameters at the knots in gains.json")
    else:
        what = "Parameters: " + ", ".join(f"{k} = {v:.9g}" for k, v in law.as_dict(params).items())
    step = ("""/* One sample: measured alpha (deg) and omega (deg/s), command r (deg) and its rate rd (deg/s), and the
 * measured dynamic pressure q_pa (Pa), the schedule's variable. Returns the law's output u (deg); send
 * jdsmc_applied(s) to the actuator (u after the limiter). */
jdsmc_real jdsmc_step_scheduled(jdsmc_state *s, jdsmc_real alpha_deg, jdsmc_real omega_dps, jdsmc_real r_deg, jdsmc_real rd_dps,
                                jdsmc_real q_pa);""" if sched else """/* One sample: measured alpha (deg) and omega (deg/s), command r (deg) and its rate rd (deg/s).
 * Returns the law's output u (deg); send jdsmc_applied(s) to the actuator (u after the limiter). */
jdsmc_real jdsmc_step(jdsmc_state *s, jdsmc_real alpha_deg, jdsmc_real omega_dps, jdsmc_real r_deg, jdsmc_real rd_dps);""")
    return f"""/* jdsmc_controller.h: the tuned {law.name} law of jdsmc, exported by `jdsmc export` (docs/export.md).
 * {what}; switching {law.switching}.
 * C99, no allocation, math.h only. float by default; compile with -DJDSMC_DOUBLE for double. */
#ifndef JDSMC_CONTROLLER_H
#define JDSMC_CONTROLLER_H

#ifdef JDSMC_DOUBLE
typedef double jdsmc_real;
#else
typedef float jdsmc_real;
#endif

#define JDSMC_SCHEDULED {int(sched)}  /* 1: jdsmc_step_scheduled (a gain schedule in Q), 0: jdsmc_step */

/* Everything the law remembers between samples (fixed size). Initialise with jdsmc_init. */
typedef struct jdsmc_state {{
    int started;           /* 0 before the first step: R(-1) := R(0) */
    jdsmc_real r_prev;     /* r(k-1), deg */
    jdsmc_real rd_prev;    /* rd(k-1), deg/s */
    jdsmc_real theta;      /* integral state theta(k-1) (SMC laws) */
    jdsmc_real e_prev;     /* e(k-1), deg */
    jdsmc_real dhat;       /* disturbance estimate dhat(k-1), deg (SMC laws) */
    jdsmc_real s_pred;     /* the reaching law's target for s(k) (SMC laws) */
    jdsmc_real armed;      /* 0 at k = 0 (no observer update yet), 1 afterwards */
    jdsmc_real v;          /* super-twisting's v (0 for the other laws) */
    jdsmc_real I;          /* PID integrator I(k-1) */
    jdsmc_real u_prev;     /* u(k-1) as the law commanded it, deg */
    jdsmc_real u_applied;  /* the limiter's output at k-1, deg: what the actuator is sent */
    unsigned long held;    /* samples not flown: an input not finite, or an output that would not be */
}} jdsmc_state;

void jdsmc_init(jdsmc_state *s);
{step}
/* The limiter's output of the last step (equal to the last u when no limiter is exported). */
jdsmc_real jdsmc_applied(const jdsmc_state *s);

/* A bad sample (an input NaN or infinite, or one that would make the output so) is not flown: the
 * state stays as it was, the step returns the last output and the actuator keeps the last command
 * (a sample-and-hold, as a flight computer's input monitor does), and it is counted here. The next
 * good sample continues as if the bad one had never come. Reset by jdsmc_init. */
unsigned long jdsmc_held(const jdsmc_state *s);

#endif
"""


def _models(plant, T) -> dict:
    """The design model ``(G, F)`` as JAX discretises it in float64 and in float32 (as a float32 run has it)."""
    with jax.enable_x64(True):
        return {k: discretize(jax.tree.map(lambda v, dt=dt: jnp.asarray(v, dt), plant), jnp.asarray(T, dt))
                for k, dt in (("float64", jnp.float64), ("float32", jnp.float32))}


def source(law, params, plant, T, limiter: dict, schedule=None, table=None) -> str:
    """The C source of ``law`` at ``params`` (or on ``schedule``) on ``plant``'s design model at ``T``
    (module docstring): the model and the coefficients computed once in float64 and once in
    float32, as JAX does in each precision. A schedule in alpha comes with its ``table``
    (:func:`alpha_tables`'s first value): ``jdsmc_step`` reads it at every step."""
    models = _models(plant, T)
    c = {}
    for key, dt in (("float64", jnp.float64), ("float32", jnp.float32)):
        with jax.enable_x64(key == "float64" or jax.config.jax_enable_x64):
            c[key] = _coefficients(law, params, models[key], dt)
    G, F = np.asarray(models["float64"].G, float), np.asarray(models["float64"].F, float)
    mats = {k: (np.asarray(m.G, float).tolist(), np.asarray(m.F, float).tolist()) for k, m in models.items()}
    step = pid_step_c(law) if law.name == "pid" else smc_step_c(law)
    smc = law.name != "pid"
    helpers = ""
    if smc:
        if law.name != "power_rate":  # power_rate's reaching law has no sw(s) of its own
            helpers = f"""/* sw(s): the law's switching function ({law.switching}, width JD_width) */
static jdsmc_real jd_sw(jdsmc_real s) {{ {switch_c(law.switching)} }}
"""
        if law.name in ("power_rate", "super_twisting"):
            if law.switching == "sign":
                helpers += "static jdsmc_real jd_sw_sign(jdsmc_real s) { return (jdsmc_real)((s > 0) - (s < 0)); }\n"
            helpers += f"""/* |s|^p sign(s) (sign switching) or its smooth form s (s^2 + w^2)^((p-1)/2) */
static jdsmc_real jd_power(jdsmc_real s, jdsmc_real p) {{ {power_c(law.switching)} }}
"""
    if schedule is None:
        sched_c = ""
        public = """jdsmc_real jdsmc_step(jdsmc_state *st, jdsmc_real alpha, jdsmc_real omega, jdsmc_real r, jdsmc_real rd) {
    return jd_step(st, &JD_COEF, alpha, omega, r, rd);
}"""
    elif schedule.variable != LOG_Q:
        sched_c = alpha_table_c(law, table)
        at = "alpha" if schedule.variable == MEASURED_ALPHA else "r"
        public = f"""jdsmc_real jdsmc_step(jdsmc_state *st, jdsmc_real alpha, jdsmc_real omega, jdsmc_real r, jdsmc_real rd) {{
    jd_coef c;
    if (!isfinite({at})) {{ st->held++; return st->u_prev; }}  /* a bad sample never indexes the table */
    jd_table(&c, {at});  /* the schedule's table at {'the measured alpha' if at == 'alpha' else 'the commanded alpha'} */
    return jd_step(st, &c, alpha, omega, r, rd);
}}"""
    else:
        sched_c = schedule_c(law, schedule, T, mats["float64"])
        public = """jdsmc_real jdsmc_step_scheduled(jdsmc_state *st, jdsmc_real alpha, jdsmc_real omega, jdsmc_real r, jdsmc_real rd,
                                jdsmc_real q_pa) {
    jd_coef c;
    if (!isfinite(q_pa)) { st->held++; return st->u_prev; }  /* a bad sample never indexes the schedule */
    jd_schedule(&c, q_pa);
    return jd_step(st, &c, alpha, omega, r, rd);
}"""
    what = "Law.prepare's coefficients below are" if schedule is None else "The knots and the model below are"
    return f"""/* jdsmc_controller.c: the tuned {law.name} law (docs/export.md). Generated; do not edit.
 * Design model (exact ZOH at T = {float(T):.9g} s): G = [[{G[0, 0]:.17g}, {G[0, 1]:.17g}], [{G[1, 0]:.17g}, {G[1, 1]:.17g}]],
 * F = [{F[0]:.17g}, {F[1]:.17g}]. {what} computed by jdsmc in float32 and in float64,
 * so that this step and the JAX step start from the same numbers. */
#include <math.h>
#include "jdsmc_controller.h"

#ifdef JDSMC_DOUBLE
#define JD_FABS fabs
#define JD_POW pow
#define JD_TANH tanh
#define JD_EXP exp
#define JD_LOG log
#define JD_LOG1P log1p
#else
#define JD_FABS fabsf
#define JD_POW powf
#define JD_TANH tanhf
#define JD_EXP expf
#define JD_LOG logf
#define JD_LOG1P log1pf
#endif

{_constants(law, c["float32"], c["float64"], limiter, schedule is None)}
{sched_c}
{helpers}
void jdsmc_init(jdsmc_state *st) {{
    st->started = 0;
    st->r_prev = st->rd_prev = st->theta = st->e_prev = st->dhat = st->s_pred = st->armed = 0;
    st->v = st->I = st->u_prev = st->u_applied = 0;
    st->held = 0;
}}

jdsmc_real jdsmc_applied(const jdsmc_state *st) {{ return st->u_applied; }}

unsigned long jdsmc_held(const jdsmc_state *st) {{ return st->held; }}

/* One sample of the law with coefficients c, then the limiter; a bad sample is held (jdsmc_held). */
static jdsmc_real jd_step(jdsmc_state *st, const jd_coef *c, jdsmc_real alpha, jdsmc_real omega, jdsmc_real r, jdsmc_real rd) {{
    if (!(isfinite(alpha) && isfinite(omega) && isfinite(r) && isfinite(rd))) {{ st->held++; return st->u_prev; }}
    const jdsmc_state before = *st;
    if (!st->started) {{ st->r_prev = r; st->rd_prev = rd; st->started = 1; }}  /* R(-1) := R(0) */
{step}
    if (!isfinite(u)) {{ *st = before; st->held++; return st->u_prev; }}  /* finite but out of range: not flown either */
    /* the flight software's limiter (jdsmc.sim.actuate): rate limit, then saturation */
    jdsmc_real ua = u;
#if JD_HAS_RATE_LIMIT
    {{ jdsmc_real du = JD_rate_limit * JD_T;
      jdsmc_real lo = st->u_applied - du, hi = st->u_applied + du;
      ua = ua < lo ? lo : (ua > hi ? hi : ua); }}
#endif
#if JD_HAS_LIMIT
    ua = ua < -JD_limit ? -JD_limit : (ua > JD_limit ? JD_limit : ua);
#endif
    st->u_applied = ua;
    st->r_prev = r; st->rd_prev = rd;
    return u;
}}

{public}
"""


def alpha_tables(law, schedule, plant, T) -> tuple[dict, dict]:
    """A schedule in alpha's table (:func:`jdsmc.sim.alpha_coef` on the design model) as JAX
    computes it in float64 and in float32: ``(for_c, for_golden)``, ``for_c[precision] = (knots,
    {field: values})`` (what the C embeds), ``for_golden[precision]`` the
    :class:`~jdsmc.sim.CoefTable` the golden runs fly: the very same numbers."""
    models = _models(plant, T)
    flat, tables = {}, {}
    for key, dt in (("float64", jnp.float64), ("float32", jnp.float32)):
        with jax.enable_x64(key == "float64" or jax.config.jax_enable_x64):
            sched = GainSchedule(log_q=jnp.asarray(schedule.log_q, dt), z=jnp.asarray(schedule.z, dt), upper=schedule.upper,
                                 variable=schedule.variable)
            ct = alpha_coef(jax.tree.map(lambda v, dt=dt: jnp.asarray(v, dt), models[key]), law, sched, jnp.asarray(T, dt))
            tables[key] = jax.tree.map(np.asarray, ct)
            flat[key] = (np.asarray(ct.x), {k: np.asarray(v) for k, v in flat_coef(law, ct.coef).items()})
    return flat, tables


def export_c(scn, law, params, out_dir, *, golden_command: int = 0, schedule=None, overwrite: bool = False, prefix: str = PREFIX) -> CExport:
    """Write ``jdsmc_controller.h``, ``jdsmc_controller.c``, ``golden.csv``, ``golden_float32.csv``
    and ``golden_check.c`` into ``out_dir`` for ``law`` at ``params`` on ``scn``'s design model and
    limiter.

    Args:
        scn: the :class:`~jdsmc.Scenario` the parameters were tuned on (design model, T, actuator).
        law: a built-in law (:data:`EXPORTABLE`), with its switching and options.
        params: the law's parameters (checked against the model).
        out_dir: where to write (created).
        golden_command: which of the scenario's commands the golden run flies.
        schedule: a :class:`~jdsmc.sim.GainSchedule` of ``law`` to export instead of ``params``
            (``jdsmc_step_scheduled``; module docstring).
        overwrite: replace files of these names already in ``out_dir``; without it they are refused
            (``jdsmc export`` decides by its manifest instead: it replaces its own earlier export).
        prefix: the public C names' prefix and the files' (``p_controller.h``, ``p_step``, ...;
            :mod:`jdsmc.output._c_names`): two controllers in one program.

    Returns:
        A :class:`CExport`.

    Raises:
        ConfigError: a user's own law (no C form), a design model scheduled on alpha, infeasible
            parameters, a file of the export's names in ``out_dir`` (without ``overwrite``).
    """

    return export_c_texts(scn, law, params, out_dir, golden_command=golden_command, schedule=schedule, overwrite=overwrite,
                          prefix=prefix)[0]


def export_c_texts(scn, law, params, out_dir, *, golden_command: int = 0, schedule=None,
                   overwrite: bool = False, prefix: str = PREFIX) -> tuple[CExport, dict[str, str]]:
    """:func:`export_c`, and the header's and the source's text by file name (what an FMU wraps:
    inside a command's output directory the files are staged until the run completes)."""
    if law.name not in EXPORTABLE:
        raise ConfigError(f"export: law {law.name!r} has no C form (its step is arbitrary JAX); the built-in laws export:"
                          f" {', '.join(EXPORTABLE)}")
    if scn.plant.model_schedule() is not None:
        raise ConfigError(f"export: plant.design_model = {scn.plant.design_model!r}: a design model scheduled on alpha has no C form yet"
                          " (the controller would carry its table of trims and models); export a design made with design_model = \"fixed\"")
    n_cmd = len(scn.commands)
    if isinstance(golden_command, bool) or not isinstance(golden_command, (int, np.integer)) or not 0 <= golden_command < n_cmd:
        raise ConfigError(f"export: golden_command = {golden_command!r}: must be an integer in 0 .. {n_cmd - 1}, the index of one of"
                          f" the scenario's {n_cmd} command(s) ({', '.join(scn.command_labels)})")
    hname, sname = c_files(check_prefix(prefix))
    law.check_type(params, "export_c")
    law.check(params, scn.model())
    files = (hname, sname, GOLDEN, GOLDEN32, HARNESS)
    there = [n for n in files if (Path(out_dir) / n).exists()]
    if there and not overwrite and _run_of(Path(out_dir) / hname) is None:  # not in a jdsmc export run (issue 50: a user's golden.csv was replaced)
        raise ConfigError(f"export_c: {Path(out_dir) / there[0]} exists{f' (and {len(there) - 1} more of its files)' if len(there) > 1 else ''};"
                          " pass overwrite=True to replace them, or choose another out_dir")
    limiter = {k: float(np.asarray(v)) for k in ("limit", "rate_limit") if (v := getattr(scn.actuator, k)) is not None}
    table, tables = (None, None) if schedule is None or schedule.variable == LOG_Q else alpha_tables(law, schedule, scn.plant, scn.T)
    runs, how = golden_runs(scn, law, params, command=golden_command, schedule=schedule, table=tables)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    texts = {hname: prefixed(header(law, params, schedule), prefix),
             sname: prefixed(source(law, params, scn.plant, scn.T, limiter, schedule, table), prefix)}
    for name, text in texts.items():
        write_text(out / name, text)
    write_text(out / HARNESS, prefixed(HARNESS_C, prefix))
    write_golden(out / GOLDEN, runs["float64"])
    write_golden(out / GOLDEN32, runs["float32"])
    sched = None if schedule is None else schedule_info(schedule, None if table is None else len(table["float64"][0]))
    info = CExport(law=law.name, params=law.as_dict(params), switching=law.switching, files=files,
                   golden_steps=int(runs["float64"]["u"].shape[0]), limiter=limiter, golden_rounding=how, schedule=sched, prefix=prefix)
    return info, texts
