/*
 * top_drive_pi.c: a top-drive speed PI controller as a native FMI 2.0 co-simulation FMU,
 * written in C: no Python in the process. Same ports, units and parameters as the pythonfmu
 * block TopDrivePI (controllers/drillsim_top_drive_pi_fmu.py), the same law as
 * drillsim.control.TopDrivePI (a PIController with bias 0 and symmetric limits):
 *
 *   e      = top_drive_speed_setpoint - top_drive_speed            [rad/s, clockwise +]
 *   I_try  = I + e * h                                              (backward Euler)
 *   u_try  = kp * (e + I_try / ti)
 *   I      = I_try unless (u_try >  torque_limit and kp*e > 0)      (conditional-integration
 *                      or (u_try < -torque_limit and kp*e < 0)       anti-windup)
 *   torque = clip(kp * (e + I / ti), -torque_limit, +torque_limit)  [N.m]
 *
 * ti = +inf gives a P controller (no integral). Each fmi2DoStep(t, h) advances the law by h
 * with the inputs present at t and holds the new torque over the next step; after
 * initialization the torque is the law at h = 0 (the proportional term of the initial
 * error), as the pythonfmu block.
 *
 * Value references: 0 top_drive_speed_setpoint, 1 top_drive_speed (inputs), 2 kp
 * [N.m.s/rad], 3 ti [s], 4 torque_limit [N.m] (fixed parameters), 5 top_drive_torque
 * (output). FMU state: get/set and serialization (24 bytes + checksum).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_api.h"

#define GUID "{c0de0000-70d0-4e1f-9a01-70bd21e00001}"

typedef enum { PH_INSTANTIATED, PH_INIT, PH_STEP, PH_TERMINATED } phase_t;

typedef struct {
    fmi2CallbackFunctions cb;
    char name[128];
    phase_t phase;
    double setpoint, speed;   /* inputs, rad/s */
    double kp, ti, limit;     /* parameters */
    double integral, torque;  /* state: integral of the error [rad], output [N.m] */
    double time;
} pi_block;

typedef struct {
    unsigned magic;
    pi_block copy;
} pi_state;
#define STATE_MAGIC 0x70695354u

static void say(const pi_block *b, fmi2Status s, const char *fmt, ...)
{
    char buf[512];
    va_list ap;
    if (b->cb.logger == NULL) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    b->cb.logger(b->cb.componentEnvironment, b->name, s, "logStatusError", "%s", buf);
}

static void defaults(pi_block *b)
{
    b->phase = PH_INSTANTIATED;
    b->setpoint = b->speed = 0.0;
    b->kp = 5.3e3;
    b->ti = 0.8;
    b->limit = 5.4232717933256e4;
    b->integral = b->torque = 0.0;
    b->time = 0.0;
}

static double raw(const pi_block *b, double e, double integral)
{
    return b->kp * (e + (isinf(b->ti) ? 0.0 : integral / b->ti));
}

/* The law over h >= 0 with the present inputs. */
static void advance(pi_block *b, double h)
{
    double e = b->setpoint - b->speed, u;
    if (!isinf(b->ti)) {
        double candidate = b->integral + e * h;
        double u_try = raw(b, e, candidate), drive = b->kp * e;
        int winding = (u_try > b->limit && drive > 0.0) || (u_try < -b->limit && drive < 0.0);
        if (!winding) b->integral = candidate;
    }
    u = raw(b, e, b->integral);
    b->torque = u > b->limit ? b->limit : (u < -b->limit ? -b->limit : u);
}

const char *fmi2GetTypesPlatform(void) { return FMI2_TYPES_PLATFORM; }
const char *fmi2GetVersion(void) { return FMI2_VERSION; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String x[])
{
    (void)on;
    (void)n;
    (void)x;
    return c != NULL ? fmi2OK : fmi2Error;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *f,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    pi_block *b;
    (void)resources;
    (void)visible;
    (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, GUID) != 0) {
        if (f != NULL && f->logger != NULL)
            f->logger(f->componentEnvironment, name, fmi2Error, "logStatusError",
                      "%s", "TopDrivePI_C: not co-simulation, or a guid of another FMU");
        return NULL;
    }
    b = (pi_block *)calloc(1, sizeof *b);
    if (b == NULL) return NULL;
    if (f != NULL) b->cb = *f;
    snprintf(b->name, sizeof b->name, "%s", name != NULL ? name : "");
    defaults(b);
    return b;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean sd, fmi2Real t1)
{
    pi_block *b = (pi_block *)c;
    (void)td;
    (void)tol;
    (void)sd;
    (void)t1;
    if (b == NULL || b->phase != PH_INSTANTIATED || !isfinite(t0)) return fmi2Error;
    b->time = t0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    pi_block *b = (pi_block *)c;
    if (b == NULL || b->phase != PH_INSTANTIATED) return fmi2Error;
    b->phase = PH_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    pi_block *b = (pi_block *)c;
    if (b == NULL || b->phase != PH_INIT) return fmi2Error;
    if (!(isfinite(b->kp) && b->kp >= 0.0) || !(b->ti > 0.0) || !(b->limit > 0.0)) {
        say(b, fmi2Error, "parameters need kp >= 0 and finite, ti > 0, torque_limit > 0; "
                          "got kp = %g, ti = %g, torque_limit = %g", b->kp, b->ti, b->limit);
        return fmi2Error;
    }
    b->integral = 0.0;
    advance(b, 0.0);
    b->phase = PH_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    pi_block *b = (pi_block *)c;
    if (b == NULL || b->phase != PH_STEP) return fmi2Error;
    b->phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    defaults((pi_block *)c);
    return fmi2OK;
}

static double *slot(pi_block *b, fmi2ValueReference vr)
{
    double *slots[] = {&b->setpoint, &b->speed, &b->kp, &b->ti, &b->limit, &b->torque};
    return vr < 6 ? slots[vr] : NULL;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    pi_block *b = (pi_block *)c;
    if (b == NULL) return fmi2Error;
    for (size_t i = 0; i < n; ++i) {
        double *p = slot(b, vr[i]);
        if (p == NULL) {
            say(b, fmi2Error, "fmi2GetReal: no variable with value reference %u", vr[i]);
            return fmi2Error;
        }
        v[i] = *p;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[])
{
    pi_block *b = (pi_block *)c;
    if (b == NULL || b->phase == PH_TERMINATED) return fmi2Error;
    for (size_t i = 0; i < n; ++i) {
        double *p = slot(b, vr[i]);
        if (p == NULL || vr[i] == 5 || (vr[i] >= 2 && b->phase == PH_STEP)) {
            say(b, fmi2Error, "fmi2SetReal: value reference %u is %s", vr[i],
                p == NULL ? "unknown" : vr[i] == 5 ? "the output"
                                                   : "a fixed parameter (set it before "
                                                     "fmi2ExitInitializationMode)");
            return fmi2Error;
        }
        *p = v[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    pi_block *b = (pi_block *)c;
    (void)no_prior;
    if (b == NULL) return fmi2Error;
    if (b->phase != PH_STEP) {
        say(b, fmi2Error, "fmi2DoStep refused: not in step mode");
        return fmi2Error;
    }
    if (!(isfinite(h) && h >= 0.0) || !isfinite(b->setpoint) || !isfinite(b->speed)) {
        say(b, fmi2Discard, "fmi2DoStep at t = %g: step %g and inputs (%g, %g) must be "
                            "finite", t, h, b->setpoint, b->speed);
        return fmi2Discard;
    }
    advance(b, h);
    b->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    pi_state *st;
    if (c == NULL || s == NULL) return fmi2Error;
    st = *s != NULL ? (pi_state *)*s : (pi_state *)calloc(1, sizeof *st);
    if (st == NULL) return fmi2Error;
    st->magic = STATE_MAGIC;
    st->copy = *(pi_block *)c;
    *s = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    pi_block *b = (pi_block *)c;
    pi_state *st = (pi_state *)s;
    fmi2CallbackFunctions cb;
    char name[128];
    if (b == NULL || st == NULL || st->magic != STATE_MAGIC) return fmi2Error;
    cb = b->cb;
    memcpy(name, b->name, sizeof name);
    *b = st->copy;
    b->cb = cb; /* the instance keeps its own callbacks and name */
    memcpy(b->name, name, sizeof name);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (c == NULL || s == NULL) return fmi2Error;
    free(*s);
    *s = NULL;
    return fmi2OK;
}

enum { BLOB_VALUES = 9, BLOB_SIZE = 8 + 8 * BLOB_VALUES + 8 };

static unsigned long long checksum(const unsigned char *p, size_t n)
{
    unsigned long long h = 0xcbf29ce484222325ull;
    for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 0x100000001b3ull;
    return h;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    if (c == NULL || s == NULL || size == NULL) return fmi2Error;
    *size = BLOB_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte out[], size_t n)
{
    const pi_state *st = (const pi_state *)s;
    const pi_block *b;
    double v[BLOB_VALUES];
    unsigned long long magic = 0x3154535049505444ull, h;
    if (c == NULL || st == NULL || st->magic != STATE_MAGIC || n != BLOB_SIZE) return fmi2Error;
    b = &st->copy;
    v[0] = (double)b->phase;
    v[1] = b->setpoint;
    v[2] = b->speed;
    v[3] = b->kp;
    v[4] = b->ti;
    v[5] = b->limit;
    v[6] = b->integral;
    v[7] = b->torque;
    v[8] = b->time;
    memcpy(out, &magic, 8);
    memcpy(out + 8, v, sizeof v);
    h = checksum((const unsigned char *)out, BLOB_SIZE - 8);
    memcpy(out + BLOB_SIZE - 8, &h, 8);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte in[], size_t n,
                                   fmi2FMUstate *s)
{
    pi_block *b = (pi_block *)c;
    pi_state *st;
    double v[BLOB_VALUES];
    unsigned long long magic = 0x3154535049505444ull, m, h;
    if (b == NULL || s == NULL) return fmi2Error;
    if (in == NULL || n != BLOB_SIZE) {
        say(b, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes, a state has %d", n, BLOB_SIZE);
        return fmi2Error;
    }
    memcpy(&m, in, 8);
    memcpy(&h, in + BLOB_SIZE - 8, 8);
    memcpy(v, in + 8, sizeof v);
    if (m != magic || h != checksum((const unsigned char *)in, BLOB_SIZE - 8) ||
        !(v[0] >= 0.0 && v[0] <= 3.0 && v[0] == floor(v[0]))) {
        say(b, fmi2Error, "fmi2DeSerializeFMUstate: not a valid TopDrivePI_C state");
        return fmi2Error;
    }
    st = (pi_state *)calloc(1, sizeof *st);
    if (st == NULL) return fmi2Error;
    st->magic = STATE_MAGIC;
    st->copy = *b;
    st->copy.phase = (phase_t)(int)v[0];
    st->copy.setpoint = v[1];
    st->copy.speed = v[2];
    st->copy.kp = v[3];
    st->copy.ti = v[4];
    st->copy.limit = v[5];
    st->copy.integral = v[6];
    st->copy.torque = v[7];
    st->copy.time = v[8];
    *s = st;
    return fmi2OK;
}

/* The rest of the co-simulation interface: nothing to do or not provided. */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[])
{
    (void)vr;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[])
{
    (void)vr;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[])
{
    (void)vr;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[])
{
    (void)vr;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[])
{
    (void)vr;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[])
{
    (void)vr;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference k[], size_t nk,
                                        const fmi2Real dk[], fmi2Real du[])
{
    (void)c;
    (void)u;
    (void)nu;
    (void)k;
    (void)nk;
    (void)dk;
    (void)du;
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer o[], const fmi2Real v[])
{
    (void)vr;
    (void)o;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer o[], fmi2Real v[])
{
    (void)vr;
    (void)o;
    (void)v;
    return c != NULL && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c)
{
    (void)c;
    return fmi2Error;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{
    (void)s;
    (void)v;
    return c != NULL ? fmi2Discard : fmi2Error;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    if (c == NULL || v == NULL) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((pi_block *)c)->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{
    (void)s;
    (void)v;
    return c != NULL ? fmi2Discard : fmi2Error;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{
    if (c == NULL || v == NULL) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *v = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{
    (void)s;
    (void)v;
    return c != NULL ? fmi2Discard : fmi2Error;
}
