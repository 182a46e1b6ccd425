"""The C99 of a law's step (docs/export.md): the SMC laws' and PID's ``jdsmc_step`` bodies, operation for
operation as the JAX step (:meth:`jdsmc.laws.Law.step`), with each switching function's C form."""

from __future__ import annotations

__all__ = ["switch_c", "power_c", "smc_step_c", "pid_step_c"]


def switch_c(kind: str) -> str:
    """The C of ``sw(s)`` (jdsmc.laws.switch)."""
    return {
        "sign": "return (jdsmc_real)((s > 0) - (s < 0));",
        "sat": "jdsmc_real y = s / JD_width; return y > 1 ? (jdsmc_real)1 : (y < -1 ? (jdsmc_real)-1 : y);",
        "tanh": "return JD_TANH(s / JD_width);",
        "frac": "return s / (JD_FABS(s) + JD_width);",
    }[kind]


def power_c(switching: str) -> str:
    """The C of ``|s|^p sign(s)`` (sign switching) or its smooth form ``s (s^2 + w^2)^((p-1)/2)`` (jdsmc.laws._smc.power)."""
    if switching == "sign":
        return "jdsmc_real a = JD_FABS(s); return a > 0 ? jd_sw_sign(s) * JD_POW(a, p) : (jdsmc_real)0;"
    return "return s * JD_POW(s * s + JD_width * JD_width, (p - (jdsmc_real)1) / (jdsmc_real)2);"


def smc_step_c(law) -> str:
    """The SMC step of jdsmc.laws._smc.smc_step_c, line for line."""
    name = law.name
    if name in ("improved", "traditional"):
        target = ("    linear = c->reach0 * s;                                  /* (1 - qT) s */\n"
                  "    switching = c->reach1 * jd_sw(s);                       /* eps T sw(s) */\n")
    elif name == "power_rate":
        target = ("    linear = c->reach0 * s;                                  /* (1 - qT) s */\n"
                  "    switching = c->reach1 * jd_power(s, c->reach2);          /* k T |s|^p sign(s) */\n")
    else:
        target = ("    linear = s + c->reach2 * st->v;                          /* s + T v */\n"
                  "    switching = c->reach0 * jd_power(s, (jdsmc_real)0.5);    /* k1 T |s|^(1/2) sign(s) */\n"
                  "    v_next = st->v - c->reach1 * jd_sw(s);                   /* v - k2 T sw(s) */\n")
    cond = law.integral == "conditional"
    aware = law.observer_input == "applied"
    lines = [
        "    jdsmc_real R1_0 = (jdsmc_real)2 * r - st->r_prev;              /* R1(k) = 2 R(k) - R(k-1) (eq. 4) */",
        "    jdsmc_real R1_1 = (jdsmc_real)2 * rd - st->rd_prev;",
        "    jdsmc_real e = r - alpha;                                      /* e(k) = r(k) - alpha(k) */",
        "    jdsmc_real e_prev = st->e_prev;",
    ]
    if cond:
        lines.append("    if (JD_LIMITER) e_prev = e_prev * (jdsmc_real)(st->u_applied == st->u_prev);  /* hold theta while the limiter acted */")
    lines += [
        "    jdsmc_real theta = st->theta + c->c2T * e_prev;                /* theta(k) = theta(k-1) + c2 T e(k-1) */",
        "    jdsmc_real s = c->Ce0 * (r - alpha) + c->Ce1 * (rd - omega);   /* s(k) = Ce (R - x) + theta */",
        "    s = s + theta;",
        "    jdsmc_real s_pred = st->s_pred;",
    ]
    if aware:
        lines.append("    if (JD_LIMITER) s_pred = s_pred - c->CeF * (st->u_applied - st->u_prev);  /* what the limiter took is not disturbance */")
    lines += [
        "    jdsmc_real dhat = st->dhat + st->armed * c->g_over_CeF * (s_pred - s);  /* dhat(k) (eq. 9) */",
        "    jdsmc_real linear, switching, v_next = st->v;",
        target.rstrip("\n"),
        "    /* u(k) = -dhat + (Ce R1 - Ce G x - (1-qT) s + eps T sw(s) + theta + c2 T e) / CeF (eq. 10) */",
        "    jdsmc_real acc = (c->Ce0 * R1_0 + c->Ce1 * R1_1) - (c->CeG0 * alpha + c->CeG1 * omega);",
        "    acc = acc - linear;",
        "    acc = acc + switching;",
        "    acc = acc + theta;",
        "    acc = acc + c->c2T * e;",
        "    jdsmc_real u = -dhat + acc * c->inv_CeF;",
        "    st->theta = theta; st->e_prev = e; st->dhat = dhat; st->s_pred = linear - switching;",
        "    st->armed = (jdsmc_real)1; st->v = v_next; st->u_prev = u;",
    ]
    return "\n".join(lines)


def pid_step_c(law) -> str:
    """The PID step of jdsmc.laws._pid._step."""
    lines = [
        "    jdsmc_real e = r - alpha;                                      /* e(k) = r(k) - alpha(k) */",
        "    jdsmc_real inc = JD_T * st->e_prev;                            /* I(k) = I(k-1) + T e(k-1) */",
    ]
    if law.integral == "conditional":
        lines.append("    if (JD_LIMITER) inc = inc * (jdsmc_real)(st->u_applied == st->u_prev);  /* conditional integration */")
    lines += [
        "    jdsmc_real integral = st->I + inc;",
        "    jdsmc_real u = c->sb_Kp * e + c->sb_Ki * integral;             /* u = sb (Kp e + Ki I + Kd (rd - omega)) */",
        "    u = u + c->sb_Kd * (rd - omega);",
        "    st->I = integral; st->e_prev = e; st->u_prev = u;",
    ]
    return "\n".join(lines)
