"""The C form of a gain schedule (docs/export.md). In ``Q``: the knots, the fixed design model and
``jd_schedule(c, q_pa)``, which interpolates the law's unconstrained parameters in ln Q, applies the
law's bijection and its ``prepare``, in double in both builds (:func:`jdsmc.sim.schedule_params`
and :meth:`jdsmc.laws.Law.prepare` in C). In alpha: the table the simulator reads
(:func:`jdsmc.sim.alpha_coef`: the law prepared at the table's knots, computed by JAX in each
precision) and ``jd_table(c, v)``, its piecewise-linear read at the measured (or commanded) alpha
in ``jdsmc_real``, operation for operation as :meth:`jdsmc.sim.CoefTable.at`.
:mod:`jdsmc.output` includes it in the source."""

from __future__ import annotations

import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.laws._params import FLOOR

__all__ = ["schedule_info", "schedule_c", "alpha_table_c", "c_literal", "coef_fields", "SMC_COEF", "PID_COEF"]


SMC_COEF = ("Ce0", "Ce1", "CeG0", "CeG1", "inv_CeF", "c2T", "g_over_CeF", "CeF", "reach0", "reach1", "reach2")
PID_COEF = ("sb_Kp", "sb_Ki", "sb_Kd")


def coef_fields(law) -> tuple[str, ...]:
    return PID_COEF if law.name == "pid" else SMC_COEF


def c_literal(v: float, double: bool) -> str:
    """A C literal that reads back as exactly ``v`` (17 significant digits in double, 9 in float)."""
    v = float(v)
    if not np.isfinite(v):
        raise ConfigError(f"export: a coefficient is {v}: the law's parameters do not give a finite controller")
    return f"{v:.16e}" if double else f"{float(np.float32(v)):.8e}f"  # always a floating literal (5.0, not 5)


def _forward_c(law, T: float, upper: dict) -> list[str]:
    """C (double) of :meth:`jdsmc.laws.Law.from_unconstrained`: each parameter from ``z[j]`` (or its pin)."""

    L = lambda v: c_literal(v, True)  # noqa: E731
    pinned, out, j = dict(law.fixed), [], 0
    for p in law.specs:
        if p.name in pinned:
            out.append(f"    double {p.name} = {L(pinned[p.name])};  /* pinned by the law */")
            continue
        up = upper.get(p.name, p.upper)
        if up is None:
            lo = p.lower + FLOOR if p.lower_open else p.lower
            out.append(f"    double {p.name} = {L(lo)} + jd_softplus(z[{j}]);  /* lower + softplus(z) */")
        else:
            sq = f"({L(FLOOR)} + {L(1.0 - 2.0 * FLOOR)} * jd_sigmoid(z[{j}]))"
            out.append(f"    double {p.name} = {L(p.lower)} + {L(up - p.lower)} * {sq}{' / JD_ST' if p.per_T else ''};"
                       f"  /* lower + (upper - lower) squash(z){' / T' if p.per_T else ''} */")
        j += 1
    return out


def _prepare_c(law) -> list[str]:
    """C (double, then rounded to jdsmc_real) of the law's ``prepare`` on the design model ``JD_SG``, ``JD_SF``."""
    if law.name == "pid":
        return ["    double sb = JD_SF1 < 0 ? -1.0 : 1.0;  /* the elevator's sign */",
                "    c->sb_Kp = (jdsmc_real)(sb * Kp); c->sb_Ki = (jdsmc_real)(sb * Ki); c->sb_Kd = (jdsmc_real)(sb * Kd);"]
    reach = {"improved": ("1.0 - q * JD_ST", "eps * JD_ST", "0.0"), "traditional": ("1.0 - q * JD_ST", "eps * JD_ST", "0.0"),
             "power_rate": ("1.0 - q * JD_ST", "k * JD_ST", "p"), "super_twisting": ("k1 * JD_ST", "k2 * JD_ST", "JD_ST")}[law.name]
    return [
        "    double CeF = c1 * JD_SF0 + JD_SF1;                                  /* Ce F, Ce = [c1, 1] */",
        "    c->Ce0 = (jdsmc_real)c1; c->Ce1 = (jdsmc_real)1; c->CeF = (jdsmc_real)CeF;",
        "    c->CeG0 = (jdsmc_real)(c1 * JD_SG00 + JD_SG10); c->CeG1 = (jdsmc_real)(c1 * JD_SG01 + JD_SG11);  /* Ce G */",
        "    c->inv_CeF = (jdsmc_real)(1.0 / CeF); c->c2T = (jdsmc_real)(c2 * JD_ST); c->g_over_CeF = (jdsmc_real)(g / CeF);",
        f"    c->reach0 = (jdsmc_real)({reach[0]}); c->reach1 = (jdsmc_real)({reach[1]}); c->reach2 = (jdsmc_real)({reach[2]});"
        "  /* the reaching law's constants */",
    ]


def schedule_c(law, sched, T, model) -> str:
    """The knots, the design model and ``jd_schedule(c, q_pa)``: interpolate ``z`` in ln Q (clamped at
    the end knots), the bijection, ``prepare`` (jdsmc.sim.schedule_params, Law.prepare). In
    double in both builds, rounded to ``jdsmc_real`` at the end (docs/export.md: why)."""
    K, n = np.shape(sched.z)
    G, F = model
    L = lambda v: c_literal(v, True)  # noqa: E731
    rows = [f"#define JD_KNOTS {K}", f"#define JD_NFREE {n}", f"#define JD_ST ({L(T)})  /* T, s */",
            "static const double JD_LQ[JD_KNOTS] = {" + ", ".join(L(v) for v in np.asarray(sched.log_q, float)) + "};  /* ln Q of the knots, ln(Pa) */",
            "static const double JD_Z[JD_KNOTS][JD_NFREE] = {" + ", ".join(
                "{" + ", ".join(L(v) for v in row) + "}" for row in np.asarray(sched.z, float)) + "};  /* the law's unconstrained parameters at the knots */"]
    rows += [f"#define JD_SG{i}{j} ({L(G[i][j])})" for i in range(2) for j in range(2)]
    rows += [f"#define JD_SF{i} ({L(F[i])})" for i in range(2)]
    interp = ["    for (j = 0; j < JD_NFREE; j++) z[j] = JD_Z[0][j];  /* one knot: fixed gains */",
              "    (void)x; (void)i; (void)w; (void)JD_LQ;"] if K == 1 else [
        "    x = x < JD_LQ[0] ? JD_LQ[0] : (x > JD_LQ[JD_KNOTS - 1] ? JD_LQ[JD_KNOTS - 1] : x);  /* constant beyond the end knots */",
        "    while (i < JD_KNOTS - 2 && JD_LQ[i + 1] <= x) i++;                 /* the knot interval of x */",
        "    w = (x - JD_LQ[i]) / (JD_LQ[i + 1] - JD_LQ[i]);",
        "    for (j = 0; j < JD_NFREE; j++) z[j] = (1.0 - w) * JD_Z[i][j] + w * JD_Z[i + 1][j];",
    ]
    body = "\n".join(_forward_c(law, T, dict(sched.upper)))
    helpers = [h for name, h in (
        ("jd_softplus", "static double jd_softplus(double v) { double m = v > 0 ? v : 0.0; return m + log1p(exp(-fabs(v))); }"),
        ("jd_sigmoid", "static double jd_sigmoid(double v) { return 1.0 / (1.0 + exp(-v)); }"),
    ) if name in body]  # only what the bijection uses (-Werror=unused-function)
    return "\n".join(rows) + "\n\n" + "\n".join(helpers) + f"""

/* The coefficients at dynamic pressure q_pa (Pa): the schedule read at ln Q, the law's bijection,
 * then prepare on the design model (jdsmc.sim.schedule_params, Law.prepare), in double. */
static void jd_schedule(jd_coef *c, jdsmc_real q_pa) {{
    double x = log((double)q_pa), w = 0, z[JD_NFREE];
    int i = 0, j;
{chr(10).join(interp)}
{body}
{chr(10).join(_prepare_c(law))}
}}
"""


def alpha_table_c(law, tables: dict) -> str:
    """The table of a schedule in alpha (``tables``: ``{"float64" | "float32": (x (K,), {field:
    (K,)})}``, the knots and the flattened coefficients as JAX computes them in each precision) and
    ``jd_table(c, v)``: clamped to the end knots, the knot interval of ``v``, then ``c[i] + w (c[i+1]
    - c[i])`` per field (jdsmc.sim.CoefTable.at, in the same order)."""
    fields = coef_fields(law)
    K = len(tables["float64"][0])
    rows = [f"#define JD_TAB_K {K}  /* the table's entries: the schedule's knots and the steps between them */", "#ifdef JDSMC_DOUBLE"]
    for name, double in (("float64", True), ("float32", False)):
        if name == "float32":
            rows.append("#else")
        x, c = tables[name]
        L = lambda v, d=double: c_literal(v, d)  # noqa: E731
        rows.append("static const jdsmc_real JD_TX[JD_TAB_K] = {" + ", ".join(L(v) for v in np.asarray(x, float)) + "};  /* alpha, deg */")
        entries = ("{" + ", ".join(L(np.asarray(c[f], float)[k]) if f in c else L(0.0) for f in fields) + "}" for k in range(K))
        rows.append("static const jd_coef JD_TAB[JD_TAB_K] = {\n    " + ",\n    ".join(entries) + "};")
    rows.append("#endif")
    if K == 1:
        body = ["    (void)v; (void)JD_TX;", "    *c = JD_TAB[0];  /* one knot: fixed gains */"]
    else:
        body = ["    jdsmc_real x = v < JD_TX[0] ? JD_TX[0] : (v > JD_TX[JD_TAB_K - 1] ? JD_TX[JD_TAB_K - 1] : v);  /* constant beyond the ends */",
                "    int i = 0;",
                "    while (i < JD_TAB_K - 2 && JD_TX[i + 1] <= x) i++;                   /* the entry interval of x */",
                "    jdsmc_real w = (x - JD_TX[i]) / (JD_TX[i + 1] - JD_TX[i]);",
                "    const jd_coef *a = &JD_TAB[i], *b = &JD_TAB[i + 1];"]
        body += [f"    c->{f} = a->{f} + w * (b->{f} - a->{f});" for f in fields]
    return "\n".join(rows) + """

/* The coefficients at v (deg): the table read piecewise linearly (jdsmc.sim.CoefTable.at). */
static void jd_table(jd_coef *c, jdsmc_real v) {
""" + "\n".join(body) + "\n}\n"


def schedule_info(schedule, table_entries: int | None) -> dict:
    """What ``export.json`` says of an exported schedule: its variable, its knots and its design model
    (a schedule in alpha: its table's ``table_entries`` too)."""
    if table_entries is None:  # a schedule in ln Q
        return {"variable": "q_pa", "knots": schedule.knots, "Q_knots_Pa": [float(v) for v in np.exp(np.asarray(schedule.log_q, float))],
                "design_model": "fixed: the scenario's design model at every Q (a scheduled design model is not exported)"}
    return {"variable": schedule.variable, "knots": schedule.knots, "alpha_knots_deg": [float(v) for v in np.asarray(schedule.log_q, float)],
            "table_entries": table_entries, "design_model": "fixed: the scenario's design model at every alpha"}
