r"""Golden vectors (docs/export.md): the closed-loop run an exported C controller is checked against.

A golden run is one closed loop of :func:`jdsmc.sim.rollout` (the simulator's own step) on a
scenario's nominal plant and limiter, with no disturbance and no noise, in float64 and in float32.
It must be rounded the way the exported C is: C99 rounds every operation once (gcc's ``-std=c99``
turns contraction off), while XLA on an FMA-capable CPU lets LLVM fuse multiply-adds into FMAs
wherever it likes. That fusion moves the float32 run by up to about 1e-3 deg here (the unrounded
product, amplified by ``1/CeF`` and carried by the observer and integrator states) and the float64
run by about 1e-11 deg: the same law, rounded differently. So the golden run is compiled without FMA:

* on x86-64, in a child process with ``XLA_FLAGS=--xla_cpu_max_isa=AVX`` (the ISA below FMA3: the
  same compiled program, with nothing to fuse into), which is as fast as any simulation;
* if this process already runs under such a flag, here;
* elsewhere, or if the child fails, op by op (``jax.disable_jit``): every operation its own
  computation, rounded once; exact, and slower (about 13 ms a step on the 2-core CI machine).

:func:`golden_runs` says which it used (``CExport.golden_rounding``). With a gain schedule the loop
recomputes the law's coefficients at every step from the scheduling variable ``Q`` (Pa) through the
schedule (:func:`jdsmc.sim.schedule_params`, the law's ``prepare``), on the fixed design model,
in float64 in both runs (as the exported C does: ``log``, ``exp`` and ``log1p`` in float32 are 1-2
ulps apart between XLA and a C library, which the observer carries to about 1e-4 deg), while ``Q`` sweeps the schedule geometrically from 0.8 times its first knot to 1.25 times its last,
so that the run crosses every knot and both clamped ends. A gain schedule in alpha instead flies the
table of the law's coefficients that the simulator reads at the measured (or commanded) alpha
(:func:`jdsmc.sim.alpha_coef`), the same numbers that the C embeds, in each run's precision.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import os
import pickle
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc import laws
from jdsmc.common._cache import enable_compilation_cache
from jdsmc.common._plugins import load_env_plugins
from jdsmc.output._io import write_text
from jdsmc.plants._linear import discretize
from jdsmc.sim._loop import loop_params, rollout
from jdsmc.sim._schedule import GainSchedule, schedule_params

__all__ = ["golden_runs", "golden_q", "COLUMNS", "HARNESS_C", "write_golden"]

#: The columns of golden.csv (DESIGN.md); a scheduled export appends ``q_pa``.
COLUMNS = ("alpha", "omega", "r", "rd", "u")
NO_FMA = "--xla_cpu_max_isa=AVX"
DTYPES = {"float64": np.float64, "float32": np.float32}


def golden_q(log_q_knots, N: int) -> np.ndarray:
    """The scheduling variable of a scheduled golden run: ``N`` values of ``Q`` (Pa) geometric from
    0.8 x the first knot to 1.25 x the last (module docstring)."""
    lq = np.asarray(log_q_knots, float)
    return np.exp(np.linspace(lq[0] + np.log(0.8), lq[-1] + np.log(1.25), N))


def _request(scn, law, params, command: int, schedule, table=None) -> dict:
    """Everything a golden run needs, as plain picklable values (a law's functions are not: it
    travels as its built-in name and its options)."""
    ref = scn.references()
    act = dataclasses.replace(scn.actuator, lag_tau=None, effectiveness=None, delay_samples=0)
    return {
        "plant": scn.plant, "T": float(scn.T), "x0": np.asarray(scn.x0, float), "actuator": act,
        "r": np.asarray(ref.r[command], float), "rd": np.asarray(ref.rd[command], float),
        "law": {"name": law.name, "switching": law.switching, "width": float(law.width), **law.options()},
        "params": {k: float(v) for k, v in law.as_dict(params).items()},
        "schedule": None if schedule is None or table is not None else {"log_q": np.asarray(schedule.log_q, float),
                                                                        "z": np.asarray(schedule.z, float), "upper": tuple(schedule.upper)},
        "table": table,  # a schedule in alpha: its table per precision (read at every step, as the exported C does)
    }


def _scheduled_coefficients(req: dict, law, N: int, dtype):
    """The law's coefficients at each step's ``Q`` (Pa, as ``dtype`` holds it: what the controller
    is handed) through the schedule, computed in float64 (as the exported C computes them in both
    builds) on the float64 design model."""

    s = req["schedule"]
    with jax.enable_x64(True):
        f64 = lambda a: jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), a)  # noqa: E731
        T = jnp.asarray(req["T"], jnp.float64)
        model = discretize(f64(req["plant"]), T)
        sched = GainSchedule(log_q=jnp.asarray(s["log_q"]), z=jnp.asarray(s["z"]), upper=s["upper"])
        q = golden_q(s["log_q"], N).astype(dtype).astype(np.float64)
        run_law, _ = law.runtime(law.params())
        coef = jax.vmap(lambda Q: run_law.prepare(schedule_params(law, sched, Q, T), model))(jnp.asarray(q))
        return jax.tree.map(np.asarray, coef), q


def _run(req: dict, dtype) -> dict[str, np.ndarray]:
    """The golden closed loop of ``req`` with every number in ``dtype`` (the columns, as NumPy)."""

    spec = req["law"]
    law = laws.get(spec["name"]).replace(**{k: v for k, v in spec.items() if k != "name"})
    N = req["r"].shape[0]
    per_step = None if req["schedule"] is None else _scheduled_coefficients(req, law, N, dtype)
    cast = lambda a: jax.tree.map(lambda v: jnp.asarray(v, dtype), a)  # noqa: E731
    with jax.enable_x64(bool(dtype == np.float64) or jax.config.jax_enable_x64):
        plant = cast(req["plant"])
        model = cast(discretize(plant, jnp.asarray(req["T"], dtype)))  # T too: a float64 T would promote a float32 run
        params = law.params(**{k: v for k, v in req["params"].items() if k in law.free_names})
        run_law, p = law.runtime(params)
        p = cast(p)  # after runtime: it rebuilds the parameters in the default precision
        table = None if req.get("table") is None else req["table"]["float64" if dtype == np.float64 else "float32"]
        lp = loop_params(run_law, p, model, plant, actuator=cast(req["actuator"]),
                         coef=None if table is None else jax.tree.map(jnp.asarray, table))
        r, rd = jnp.asarray(req["r"], dtype), jnp.asarray(req["rd"], dtype)
        out = {}
        if per_step is not None:  # per-step coefficients from Q(k); the truth's matrices per step (a varying loop)
            coef, q = per_step
            tile = lambda a: jnp.broadcast_to(a, (N, *a.shape))  # noqa: E731
            lp = lp._replace(coef=cast(coef), plant=jax.tree.map(tile, lp.plant))
            out["q_pa"] = q.astype(dtype)
        tr = jax.jit(rollout, static_argnums=0)(run_law, lp, jnp.asarray(req["x0"], dtype), r, rd, jnp.zeros_like(r), None)
        return {c: np.asarray(getattr(tr, c)) for c in COLUMNS} | out | {"u_applied": np.asarray(tr.u_applied), "s": np.asarray(tr.s)}


def _contraction_free() -> bool:
    """Whether this process's XLA was started without FMA (``--xla_cpu_max_isa`` at or below AVX)."""
    isa = re.findall(r"--xla_cpu_max_isa=(\w+)", os.environ.get("XLA_FLAGS", ""))
    return bool(isa) and isa[-1].upper() in ("SSE4_2", "AVX")


def _in_child(req: dict) -> dict[str, dict[str, np.ndarray]]:
    """Both runs of ``req`` in a child process whose XLA has no FMA (module docstring)."""
    with tempfile.TemporaryDirectory(prefix="jdsmc-golden-") as d:
        src, dst = Path(d) / "request.pkl", Path(d) / "runs.pkl"
        src.write_bytes(pickle.dumps(req))
        # the persistent cache keys a program by XLA_FLAGS: the child loads only what a child without FMA compiled
        env = dict(os.environ, XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} {NO_FMA}".strip(), JAX_PLATFORMS="cpu")
        subprocess.run([sys.executable, "-m", "jdsmc.output._golden", str(src), str(dst)], env=env, check=True, capture_output=True, timeout=1800)
        return pickle.loads(dst.read_bytes())


def _unimportable(req: dict) -> str | None:
    """Why a child process could not rebuild ``req``'s plant (its class defined in ``__main__``, the
    script or notebook that runs the export, which the child does not import), or ``None``."""
    cls = type(req["plant"])
    if cls.__module__ == "__main__" or "<locals>" in cls.__qualname__:
        return (f"the plant class {cls.__qualname__} is defined in {'__main__ (the running script or notebook)' if cls.__module__ == '__main__' else 'a function'},"
                " which the child process cannot import; define it in a module or a plugin file (JDSMC_PLUGINS) for the faster"
                " compiled golden run")
    return None


def golden_runs(scn, law, params, *, command: int = 0, schedule=None, table=None) -> tuple[dict[str, dict[str, np.ndarray]], str]:
    """The golden run of ``law`` at ``params`` (or on ``schedule``) on ``scn``, in float64 and
    float32, rounded as C99 rounds (module docstring). A schedule in alpha comes with its
    ``table`` (``{precision: CoefTable}``, :func:`jdsmc.output.alpha_tables`): the run reads it at
    every step, as the simulator and the exported C do.

    Returns:
        ``({"float64": columns, "float32": columns}, how)``: the columns ``alpha, omega, r, rd, u``
        (``q_pa`` with a schedule; ``u_applied`` and ``s`` besides) and which way they were computed.
    """
    req = _request(scn, law, params, command, schedule, table)
    both = lambda: {name: _run(req, dt) for name, dt in DTYPES.items()}  # noqa: E731
    if _contraction_free():
        return both(), "compiled without FMA (this process: XLA_FLAGS " + NO_FMA + ")"
    why = f"this CPU is {platform.machine()}, not x86-64"
    unimportable = _unimportable(req)
    if unimportable:  # the child could not unpickle it: say so, do not let a failed child pass for a reason
        why = unimportable
    elif platform.machine().lower() in ("x86_64", "amd64"):
        try:
            return _in_child(req), f"compiled without FMA (a child process with XLA_FLAGS {NO_FMA})"
        except (subprocess.SubprocessError, OSError, pickle.PickleError, EOFError) as err:
            why = f"the child process failed ({type(err).__name__})"
    with jax.disable_jit():
        return both(), f"op by op (jax.disable_jit), {why}"


HARNESS_C = r"""/* golden_check.c: replay golden.csv through the exported controller; print the largest |u - u_golden|.
 * cc -std=c99 -O2 -ffp-contract=off golden_check.c jdsmc_controller.c -lm -o golden_check && ./golden_check
 * reads golden_float32.csv (the JAX float32 run); with -DJDSMC_DOUBLE, golden.csv (the float64 run).
 * A scheduled controller's file has a last column q_pa, its scheduling variable.
 * Exit 1 if a line cannot be read, if the file has no step, or if a controller output (or a golden u)
 * is not finite: NaN compares false, so it would otherwise never raise the maximum. */
#include <stdio.h>
#include <math.h>
#include "jdsmc_controller.h"

int main(int argc, char **argv) {
#ifdef JDSMC_DOUBLE
    const char *path = argc > 1 ? argv[1] : "golden.csv";
#else
    const char *path = argc > 1 ? argv[1] : "golden_float32.csv";
#endif
    FILE *f = fopen(path, "r");
    char line[512];
    jdsmc_state s;
    double worst = 0.0;
    long n = 0, first_bad = -1;
    if (!f) { fprintf(stderr, "cannot open %s\n", path); return 1; }
    if (!fgets(line, sizeof line, f)) { fclose(f); return 1; }  /* the header */
    jdsmc_init(&s);
    while (fgets(line, sizeof line, f)) {
        long k; double alpha, omega, r, rd, u, q = 0.0, uc;
        int want = 6 + JDSMC_SCHEDULED;
        if (sscanf(line, "%ld,%lf,%lf,%lf,%lf,%lf,%lf", &k, &alpha, &omega, &r, &rd, &u, &q) != want) {
            fprintf(stderr, "%s: cannot read line %ld\n", path, n + 2); fclose(f); return 1;
        }
#if JDSMC_SCHEDULED
        uc = (double)jdsmc_step_scheduled(&s, (jdsmc_real)alpha, (jdsmc_real)omega, (jdsmc_real)r, (jdsmc_real)rd, (jdsmc_real)q);
#else
        (void)q;
        uc = (double)jdsmc_step(&s, (jdsmc_real)alpha, (jdsmc_real)omega, (jdsmc_real)r, (jdsmc_real)rd);
#endif
        double d = fabs(uc - u);
        if (!isfinite(d)) {
            if (first_bad < 0) first_bad = k;
        } else if (d > worst) {
            worst = d;
        }
        n++;
    }
    fclose(f);
    if (n == 0) { fprintf(stderr, "%s: no steps after the header\n", path); return 1; }
    if (first_bad >= 0) {
        printf("%ld steps, NOT finite from step k = %ld (controller output or golden u); max |u - u_golden| over the finite"
               " steps = %.3e deg\n", n, first_bad, worst);
        return 1;
    }
    printf("%ld steps, max |u - u_golden| = %.3e deg\n", n, worst);
    return 0;
}
"""


def write_golden(path, cols: dict) -> None:
    """``k, alpha, omega, r, rd, u`` (and ``q_pa`` for a schedule) of a golden run, every number as
    its shortest exact decimal."""
    names = ["alpha", "omega", "r", "rd", "u", *(["q_pa"] if "q_pa" in cols else [])]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["k", *names])
    arrays = [np.asarray(cols[c]) for c in names]
    for k in range(arrays[0].shape[0]):
        w.writerow([k, *(repr(a[k].item()) for a in arrays)])

    write_text(Path(path), buf.getvalue())


def _main(argv: list[str]) -> None:
    enable_compilation_cache()  # as the CLI's: a second export of the same loop loads its golden programs
    load_env_plugins()  # the parent's plugins (JDSMC_PLUGINS): its plant and law classes unpickle by reference
    req = pickle.loads(Path(argv[0]).read_bytes())
    Path(argv[1]).write_bytes(pickle.dumps({name: _run(req, dt) for name, dt in DTYPES.items()}))


if __name__ == "__main__":
    with contextlib.suppress(BrokenPipeError):
        _main(sys.argv[1:])
