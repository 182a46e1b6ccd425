/* fmi2_slave.c: the FMI 2.0 co-simulation interface of a jdsmc controller (docs/export.md).
 *
 * Compiled as one unit with jdsmc_controller.c by the generated jdsmc_fmu.c, which defines
 *   JD_FMU_GUID       the FMU's guid (modelDescription.xml)
 *   JD_FMU_T          the controller's sample time, s
 *   JD_FMU_Q_INPUT    1 when the law is scheduled on the dynamic pressure (input q_pa), else 0
 *   JD_FMU_NPAR       the number of documented gains, and JD_FMU_PAR / JD_FMU_PAR_NAME their values and names
 * and JDSMC_DOUBLE for the double variant.
 *
 * Value references (modelDescription.xml): Real 0 alpha, 1 omega, 2 r, 3 rd (inputs), 4 q_pa (input of a
 * schedule in Q), 5 u, 6 u_applied (outputs), 7 T, 100 + i the gains (fixed parameters); Integer 0 held.
 *
 * fmi2DoStep(t, h) runs h / T controller steps on the inputs set before it (held over the step) and leaves
 * the last step's u and u_applied in the outputs: u_applied is what the actuator is sent until the next
 * communication point. A step that is not a whole number of samples is refused (fmi2Error, logged); a
 * sample whose input is not finite is held (jdsmc_held) and reported with fmi2Warning, never a NaN out.
 * The gains are compiled in (their coefficients are prepared on the design model); setting one to another
 * value is refused with the fix (re-export). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_ALPHA = 0, VR_OMEGA, VR_R, VR_RD, VR_Q, VR_U, VR_UA, VR_T, VR_PAR = 100 };
enum { MODE_INSTANTIATED, MODE_INIT, MODE_STEP, MODE_TERMINATED, MODE_ERROR };

typedef struct {
    jdsmc_state st;
    fmi2Real in[5];  /* alpha, omega, r, rd, q_pa as last set */
    fmi2Real u, ua, time;
    int mode;
    fmi2Boolean logging;
    char name[128];
    fmi2CallbackFunctions cb;
} jd_fmu;

static void jd_log(jd_fmu *m, fmi2Status status, const char *category, const char *fmt, ...) {
    char msg[512], esc[1024];
    size_t i, j;
    va_list ap;
    if (!m->cb.logger || (!m->logging && status < fmi2Warning)) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* the message is the format, with no arguments: read whole by a logger that formats and by one that does not */
    for (i = j = 0; msg[i] && j + 2 < sizeof esc; i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = 0;
    m->cb.logger(m->cb.componentEnvironment, m->name, status, category, esc);
}

static void jd_reset(jd_fmu *m) {
    jdsmc_init(&m->st);
    memset(m->in, 0, sizeof m->in);
    m->u = m->ua = m->time = 0;
    m->mode = MODE_INSTANTIATED;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;
    ((jd_fmu *)c)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    jd_fmu *m;
    (void)resources; (void)visible;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, JD_FMU_GUID) != 0) {
        if (cb && cb->logger)
            cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                       type != fmi2CoSimulation ? "this FMU is co-simulation only"
                                                : "fmi2Instantiate: the guid is not this FMU's " JD_FMU_GUID " (a modelDescription.xml of another build?)");
        return NULL;
    }
    m = (jd_fmu *)calloc(1, sizeof *m);
    if (!m) return NULL;
    if (cb) m->cb = *cb;
    m->logging = logging;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "jdsmc");
    jd_reset(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start, fmi2Boolean stopDefined,
                               fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((jd_fmu *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ((jd_fmu *)c)->mode = MODE_INIT; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((jd_fmu *)c)->mode = MODE_STEP; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { ((jd_fmu *)c)->mode = MODE_TERMINATED; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { jd_reset((jd_fmu *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    jd_fmu *m = (jd_fmu *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] <= VR_Q && (vr[i] != VR_Q || JD_FMU_Q_INPUT)) v[i] = m->in[vr[i]];
        else if (vr[i] == VR_U) v[i] = m->u;
        else if (vr[i] == VR_UA) v[i] = m->ua;
        else if (vr[i] == VR_T) v[i] = JD_FMU_T;
        else if (vr[i] >= VR_PAR && vr[i] < VR_PAR + JD_FMU_NPAR) v[i] = JD_FMU_PAR[vr[i] - VR_PAR];
        else { jd_log(m, fmi2Error, "logStatusError", "fmi2GetReal: no Real with value reference %u", (unsigned)vr[i]); return fmi2Error; }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    jd_fmu *m = (jd_fmu *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] <= VR_Q && (vr[i] != VR_Q || JD_FMU_Q_INPUT)) m->in[vr[i]] = v[i];  /* not finite: held at the step */
        else if (vr[i] == VR_T && v[i] == JD_FMU_T) continue;
        else if (vr[i] >= VR_PAR && vr[i] < VR_PAR + JD_FMU_NPAR && v[i] == JD_FMU_PAR[vr[i] - VR_PAR]) continue;
        else if (vr[i] == VR_T || (vr[i] >= VR_PAR && vr[i] < VR_PAR + JD_FMU_NPAR)) {
            jd_log(m, fmi2Error, "logStatusError",
                   "fmi2SetReal: %s = %.17g: this FMU's gains and sample time are compiled in (%s = %.17g; the law's coefficients are"
                   " prepared on the design model); export the new gains with `jdsmc export --fmu` instead",
                   vr[i] == VR_T ? "T" : JD_FMU_PAR_NAME[vr[i] - VR_PAR], v[i], vr[i] == VR_T ? "T" : JD_FMU_PAR_NAME[vr[i] - VR_PAR],
                   vr[i] == VR_T ? JD_FMU_T : JD_FMU_PAR[vr[i] - VR_PAR]);
            return fmi2Error;
        } else {
            jd_log(m, fmi2Error, "logStatusError", "fmi2SetReal: no settable Real with value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    jd_fmu *m = (jd_fmu *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] != 0) { jd_log(m, fmi2Error, "logStatusError", "fmi2GetInteger: no Integer with value reference %u", (unsigned)vr[i]); return fmi2Error; }
        v[i] = (fmi2Integer)jdsmc_held(&m->st);
    }
    return fmi2OK;
}

static fmi2Status jd_none(fmi2Component c, const char *what, size_t n) {
    if (n == 0) return fmi2OK;
    jd_log((jd_fmu *)c, fmi2Error, "logStatusError", "%s: this FMU has no such variable", what);
    return fmi2Error;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)vr; (void)v;
    return jd_none(c, "fmi2SetInteger (held is an output)", n);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; return jd_none(c, "fmi2GetBoolean", n); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; return jd_none(c, "fmi2SetBoolean", n); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)v; return jd_none(c, "fmi2GetString", n); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; return jd_none(c, "fmi2SetString", n); }

/* The whole state is one struct: a copy is a snapshot (canGetAndSetFMUstate). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    if (!*s && !(*s = malloc(sizeof(jd_fmu)))) return fmi2Error;
    memcpy(*s, c, sizeof(jd_fmu));
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    jd_fmu *m = (jd_fmu *)c;
    jd_fmu keep = *m;
    memcpy(m, s, sizeof(jd_fmu));
    m->cb = keep.cb; m->logging = keep.logging;  /* the snapshot's state, this instance's environment */
    memcpy(m->name, keep.name, sizeof m->name);
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) { (void)s; (void)size; return jd_none(c, "fmi2SerializedFMUstateSize (not supported)", 1); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) { (void)s; (void)b; (void)size; return jd_none(c, "fmi2SerializeFMUstate (not supported)", 1); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) { (void)b; (void)size; (void)s; return jd_none(c, "fmi2DeSerializeFMUstate (not supported)", 1); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference k[], size_t nk,
                                        const fmi2Real dk[], fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return jd_none(c, "fmi2GetDirectionalDerivative (not supported)", 1);
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) {
    (void)vr; (void)o; (void)v;
    return jd_none(c, "fmi2SetRealInputDerivatives (a sampled controller holds its inputs)", n);
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) {
    (void)vr; (void)o; (void)v;
    return jd_none(c, "fmi2GetRealOutputDerivatives (not supported)", n);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    jd_fmu *m = (jd_fmu *)c;
    double steps = h / JD_FMU_T, n = floor(steps + 0.5);
    unsigned long held = jdsmc_held(&m->st);
    long i;
    (void)noSetPrior;
    if (m->mode != MODE_STEP) {
        jd_log(m, fmi2Error, "logStatusError", "fmi2DoStep: call fmi2ExitInitializationMode first");
        return fmi2Error;
    }
    if (!(n >= 1) || fabs(steps - n) > 1e-9 * n) {
        jd_log(m, fmi2Error, "logStatusError",
               "fmi2DoStep(t = %.17g, h = %.17g): the communication step must be a whole number of the controller's samples"
               " (T = %.17g s); h / T = %.17g. Use h = n * T", t, h, (double)JD_FMU_T, steps);
        return fmi2Error;
    }
    for (i = 0; i < (long)n; i++) {
#if JD_FMU_Q_INPUT
        m->u = jdsmc_step_scheduled(&m->st, (jdsmc_real)m->in[0], (jdsmc_real)m->in[1], (jdsmc_real)m->in[2], (jdsmc_real)m->in[3],
                                    (jdsmc_real)m->in[4]);
#else
        m->u = jdsmc_step(&m->st, (jdsmc_real)m->in[0], (jdsmc_real)m->in[1], (jdsmc_real)m->in[2], (jdsmc_real)m->in[3]);
#endif
        m->ua = jdsmc_applied(&m->st);
    }
    m->time = t + h;
    if (jdsmc_held(&m->st) != held) {
        jd_log(m, fmi2Warning, "logStatusWarning",
               "fmi2DoStep(t = %.17g): %lu sample(s) held: an input (alpha, omega, r, rd%s) was not finite, or made the output so;"
               " u and u_applied keep their last values (held = %lu)", t, jdsmc_held(&m->st) - held, JD_FMU_Q_INPUT ? ", q_pa" : "",
               jdsmc_held(&m->st));
        return fmi2Warning;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return jd_none(c, "fmi2CancelStep (fmi2DoStep never returns fmi2Pending)", 1); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)s; (void)v; return jd_none(c, "fmi2GetStatus", 1); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s == fmi2LastSuccessfulTime) { *v = ((jd_fmu *)c)->time; return fmi2OK; }
    return jd_none(c, "fmi2GetRealStatus", 1);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)s; (void)v; return jd_none(c, "fmi2GetIntegerStatus", 1); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s == fmi2Terminated) { *v = fmi2False; return fmi2OK; }
    return jd_none(c, "fmi2GetBooleanStatus", 1);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)s; (void)v; return jd_none(c, "fmi2GetStringStatus", 1); }
