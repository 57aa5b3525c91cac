/*
 * host.c: a minimal FMI 2.0 co-simulation master, as a test rig's or a PLC runtime's C host
 * would be: dlopen the FMU's binary, instantiate, step, print the outputs. No Python.
 *
 *   host plant DIR GUID H N HOOK TORQUE FLOW
 *       open loop: the extracted plant FMU in DIR (DrillString or LumpedDrillString: the
 *       library in DIR/binaries/linux64 names the model), inputs held at HOOK [N],
 *       TORQUE [N.m], FLOW [m3/s], N steps of H [s]; prints t and the 17 Real outputs and
 *       on_bottom (CSV, %.17g) after initialization and after every step.
 *   host loop DIR GUID CDIR CID CGUID H N T_STEP SPEED KP TI LIMIT
 *       closed loop: the plant and a top-drive PI controller FMU (extracted in CDIR, model
 *       identifier CID): the controller's set point steps 0 -> SPEED [rad/s] at T_STEP [s],
 *       its measurement is the plant's top_drive_speed and its torque drives the plant; the
 *       hook load is held at the plant's static_hook_load (the string hangs at rest in the
 *       block: no hoist loop). Jacobi coupling: both FMUs step from the outputs of the last
 *       communication point. Prints t, top_drive_speed, top_drive_torque, surface_torque,
 *       bit_speed, block_position.
 *   host states DIR GUID
 *       FMU-state checks: serialize, corrupt a byte / truncate, deserialize (must be
 *       fmi2Error), then the instance still steps; prints "states ok".
 *
 * Value references are the plant's (fmu_src/native/fmi2_plant.c): inputs 0..2, Real
 * outputs 3..19, on_bottom 20; the controller's those of TopDrivePI (0 set point, 1 speed,
 * 2 kp, 3 ti, 4 torque_limit, 5 torque). Exit status 0 on success, 1 on any FMI error.
 */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_api.h"

typedef struct {
    void *lib;
    fmi2Component c;
    const char *(*GetVersion)(void);
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                  fmi2Real);
    fmi2Status (*EnterInitializationMode)(fmi2Component);
    fmi2Status (*ExitInitializationMode)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
    fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
    fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference *, size_t,
                             fmi2Boolean *);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*GetFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SetFMUstate)(fmi2Component, fmi2FMUstate);
    fmi2Status (*FreeFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t *);
    fmi2Status (*SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte *, size_t);
    fmi2Status (*DeSerializeFMUstate)(fmi2Component, const fmi2Byte *, size_t,
                                      fmi2FMUstate *);
} fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s %s %d] ", name, category, (int)status);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (p == NULL) {
        fprintf(stderr, "host: missing symbol %s: %s\n", name, dlerror());
        exit(1);
    }
    return p;
}

#define LOAD(f, name) *(void **)(&(f)->name) = sym((f)->lib, "fmi2" #name)

/* The model identifier: the name of the one .so in DIR/binaries/linux64 (into id). */
static void find_identifier(const char *dir, char *id, size_t len)
{
    char path[4096];
    DIR *d;
    struct dirent *e;
    snprintf(path, sizeof path, "%s/binaries/linux64", dir);
    d = opendir(path);
    if (d == NULL) {
        fprintf(stderr, "host: no folder %s\n", path);
        exit(1);
    }
    id[0] = '\0';
    while ((e = readdir(d)) != NULL) {
        size_t n = strlen(e->d_name);
        if (n > 3 && strcmp(e->d_name + n - 3, ".so") == 0 && n - 3 < len) {
            memcpy(id, e->d_name, n - 3);
            id[n - 3] = '\0';
        }
    }
    closedir(d);
    if (id[0] == '\0') {
        fprintf(stderr, "host: no shared library in %s\n", path);
        exit(1);
    }
}

static void open_fmu(fmu *f, const char *dir, const char *id_or_null, const char *guid,
                     const char *instance)
{
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    char path[4096], uri[4096], id[256];
    if (id_or_null != NULL)
        snprintf(id, sizeof id, "%s", id_or_null);
    else
        find_identifier(dir, id, sizeof id);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) {
        fprintf(stderr, "host: dlopen %s: %s\n", path, dlerror());
        exit(1);
    }
    LOAD(f, GetVersion);
    LOAD(f, Instantiate);
    LOAD(f, FreeInstance);
    LOAD(f, SetupExperiment);
    LOAD(f, EnterInitializationMode);
    LOAD(f, ExitInitializationMode);
    LOAD(f, Terminate);
    LOAD(f, GetReal);
    LOAD(f, SetReal);
    LOAD(f, GetBoolean);
    LOAD(f, DoStep);
    LOAD(f, GetFMUstate);
    LOAD(f, SetFMUstate);
    LOAD(f, FreeFMUstate);
    LOAD(f, SerializedFMUstateSize);
    LOAD(f, SerializeFMUstate);
    LOAD(f, DeSerializeFMUstate);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    f->c = f->Instantiate(instance, fmi2CoSimulation, guid, uri, &callbacks, fmi2False,
                          fmi2False);
    if (f->c == NULL) {
        fprintf(stderr, "host: fmi2Instantiate of %s failed\n", id);
        exit(1);
    }
}

static void check(fmi2Status s, const char *what)
{
    if (s != fmi2OK) {
        fprintf(stderr, "host: %s returned status %d\n", what, (int)s);
        exit(1);
    }
}

static void start(fmu *f)
{
    check(f->SetupExperiment(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "SetupExperiment");
    check(f->EnterInitializationMode(f->c), "EnterInitializationMode");
    check(f->ExitInitializationMode(f->c), "ExitInitializationMode");
}

static void close_fmu(fmu *f)
{
    check(f->Terminate(f->c), "Terminate");
    f->FreeInstance(f->c);
    dlclose(f->lib);
}

enum { N_OUT = 17 };

static void print_plant(fmu *p, double t)
{
    fmi2ValueReference vr[N_OUT];
    fmi2ValueReference vb = 20;
    double y[N_OUT];
    fmi2Boolean on_bottom;
    for (int k = 0; k < N_OUT; ++k) vr[k] = (fmi2ValueReference)(3 + k);
    check(p->GetReal(p->c, vr, N_OUT, y), "GetReal");
    check(p->GetBoolean(p->c, &vb, 1, &on_bottom), "GetBoolean");
    printf("%.17g", t);
    for (int k = 0; k < N_OUT; ++k) printf(",%.17g", y[k]);
    printf(",%d\n", on_bottom ? 1 : 0);
}

static int run_plant(char **a)
{
    fmu p;
    const double h = atof(a[2]);
    const long n = atol(a[3]);
    const fmi2ValueReference vin[3] = {0, 1, 2};
    const double u[3] = {atof(a[4]), atof(a[5]), atof(a[6])};
    open_fmu(&p, a[0], NULL, a[1], "plant");
    start(&p);
    check(p.SetReal(p.c, vin, 3, u), "SetReal");
    print_plant(&p, 0.0);
    for (long k = 0; k < n; ++k) {
        check(p.DoStep(p.c, (double)k * h, h, fmi2True), "DoStep");
        print_plant(&p, (double)(k + 1) * h);
    }
    close_fmu(&p);
    return 0;
}

static int run_loop(char **a)
{
    fmu p, c;
    const double h = atof(a[5]);
    const long n = atol(a[6]);
    const double t_step = atof(a[7]), speed = atof(a[8]);
    const fmi2ValueReference vpar[3] = {2, 3, 4};
    const double par[3] = {atof(a[9]), atof(a[10]), atof(a[11])};
    const fmi2ValueReference v_static = 3 + 16, v_speed = 3 + 6, v_torque_out = 5;
    const fmi2ValueReference v_surface = 3 + 4, v_bit = 3 + 10, v_block = 3 + 9;
    const fmi2ValueReference v_hook = 0, v_torque_in = 1, v_sp = 0, v_meas = 1;
    double hook, w, tq, sc, bit, block;
    open_fmu(&p, a[0], "DrillString", a[1], "plant");
    open_fmu(&c, a[2], a[3], a[4], "controller");
    check(c.SetupExperiment(c.c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "SetupExperiment");
    check(c.EnterInitializationMode(c.c), "EnterInitializationMode");
    check(c.SetReal(c.c, vpar, 3, par), "SetReal(controller parameters)");
    check(c.ExitInitializationMode(c.c), "ExitInitializationMode");
    start(&p);
    check(p.GetReal(p.c, &v_static, 1, &hook), "GetReal(static_hook_load)");
    check(p.SetReal(p.c, &v_hook, 1, &hook), "SetReal(hook_load)");
    printf("t,top_drive_speed,top_drive_torque,surface_torque,bit_speed,block_position\n");
    for (long k = 0; k <= n; ++k) {
        double t = (double)k * h, sp = t >= t_step - 1e-9 ? speed : 0.0;
        check(p.GetReal(p.c, &v_speed, 1, &w), "GetReal");
        check(p.GetReal(p.c, &v_surface, 1, &sc), "GetReal");
        check(p.GetReal(p.c, &v_bit, 1, &bit), "GetReal");
        check(p.GetReal(p.c, &v_block, 1, &block), "GetReal");
        check(c.GetReal(c.c, &v_torque_out, 1, &tq), "GetReal");
        printf("%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, w, tq, sc, bit, block);
        if (k == n) break;
        /* Jacobi: both take the outputs of this communication point */
        check(c.SetReal(c.c, &v_sp, 1, &sp), "SetReal");
        check(c.SetReal(c.c, &v_meas, 1, &w), "SetReal");
        check(p.SetReal(p.c, &v_torque_in, 1, &tq), "SetReal");
        check(c.DoStep(c.c, t, h, fmi2True), "DoStep(controller)");
        check(p.DoStep(p.c, t, h, fmi2True), "DoStep(plant)");
    }
    close_fmu(&c);
    close_fmu(&p);
    return 0;
}

static int run_states(char **a)
{
    fmu p;
    fmi2FMUstate s = NULL, bad = NULL;
    size_t size = 0;
    fmi2Byte *blob;
    const fmi2ValueReference vin[3] = {0, 1, 2}, vspeed = 3 + 6;
    const double u[3] = {4.0e5, 8.0e3, 0.0};
    double w1, w2;
    open_fmu(&p, a[0], "DrillString", a[1], "plant");
    start(&p);
    check(p.SetReal(p.c, vin, 3, u), "SetReal");
    check(p.DoStep(p.c, 0.0, 0.1, fmi2True), "DoStep");
    check(p.GetFMUstate(p.c, &s), "GetFMUstate");
    check(p.SerializedFMUstateSize(p.c, s, &size), "SerializedFMUstateSize");
    blob = (fmi2Byte *)malloc(size);
    check(p.SerializeFMUstate(p.c, s, blob, size), "SerializeFMUstate");
    for (size_t cut = 0; cut < size; cut += size / 7 + 1) /* truncated */
        if (p.DeSerializeFMUstate(p.c, blob, cut, &bad) != fmi2Error) return 1;
    for (size_t i = 0; i < size; i += size / 13 + 1) { /* one byte flipped */
        blob[i] ^= 0x5a;
        if (p.DeSerializeFMUstate(p.c, blob, size, &bad) != fmi2Error) return 1;
        blob[i] ^= 0x5a;
    }
    check(p.DoStep(p.c, 0.1, 0.1, fmi2True), "DoStep after bad blobs");
    check(p.GetReal(p.c, &vspeed, 1, &w1), "GetReal");
    check(p.DeSerializeFMUstate(p.c, blob, size, &bad), "DeSerializeFMUstate");
    check(p.SetFMUstate(p.c, bad), "SetFMUstate");
    check(p.DoStep(p.c, 0.1, 0.1, fmi2True), "DoStep after restore");
    check(p.GetReal(p.c, &vspeed, 1, &w2), "GetReal");
    if (w1 != w2) {
        fprintf(stderr, "host: restored run differs: %.17g vs %.17g\n", w1, w2);
        return 1;
    }
    check(p.FreeFMUstate(p.c, &s), "FreeFMUstate");
    check(p.FreeFMUstate(p.c, &bad), "FreeFMUstate");
    free(blob);
    close_fmu(&p);
    printf("states ok\n");
    return 0;
}

int main(int argc, char **argv)
{
    if (argc == 9 && strcmp(argv[1], "plant") == 0) return run_plant(argv + 2);
    if (argc == 14 && strcmp(argv[1], "loop") == 0) return run_loop(argv + 2);
    if (argc == 4 && strcmp(argv[1], "states") == 0) return run_states(argv + 2);
    fprintf(stderr, "usage: host plant DIR GUID H N HOOK TORQUE FLOW\n"
                    "       host loop DIR GUID CDIR CID CGUID H N T_STEP SPEED KP TI LIMIT\n"
                    "       host states DIR GUID\n");
    return 2;
}
