/* A minimal non-Python FMI 2.0 co-simulation host for the solid FMU (tests/test_fmu.py compiles and runs it).
 *
 *   fmu_host LIBPYTHON BINARY RESOURCE_URI GUID STEP_SIZE STEPS VR... [+ BINARY RESOURCE_URI GUID VR...]
 *
 * LIBPYTHON  a shared Python library to load first with RTLD_GLOBAL, as a host that has Python would, or "-": the
 *            host loads nothing but the FMU (its binary then finds and starts the Python it was built with)
 * BINARY     binaries/linux64/<modelIdentifier>.so of the extracted FMU
 * RESOURCE_URI file:///.../resources of the extracted FMU
 * GUID       the guid of modelDescription.xml
 * STEP_SIZE, STEPS  communication step [s] and number of steps from t = 0
 * VR...      value references of the real variables printed after initialisation and after every step
 *
 * After "+", a second FMU (another build) in the same process, stepped in lockstep with the first; its values
 * follow the first's on each line.
 * Before initialising it calls fmi2DoStep once on each, which the FMU must refuse (fmi2Error) without harm.
 * Output: "before_init_status S" (each FMU), then one line "t v1 v2 ..." per communication point (%.17g), then
 * "done".
 * Exit status 0 on success, 1 on a failed call (the FMU's log messages go to stderr).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the FMI 2.0 types and functions this host uses (as in fmi2FunctionTypes.h of the standard) */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Mode)(fmi2Component);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef void (*FreeInstance)(fmi2Component);

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    (void)category;
    fprintf(stderr, "[%s status %d] ", instance, (int)status);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "fmu_host: %s not found: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}

static int check(fmi2Status s, const char *what) {
    if (s != fmi2OK && s != fmi2Warning) {
        fprintf(stderr, "fmu_host: %s returned status %d\n", what, (int)s);
        return 0;
    }
    return 1;
}

typedef struct {
    Instantiate instantiate;
    SetupExperiment setup;
    Mode enter, exit_init, terminate;
    DoStep do_step;
    GetReal get_real;
    FreeInstance free_instance;
    fmi2Component c;
    size_t nvr;
    fmi2ValueReference vr[16];
    fmi2Real values[16];
} fmu;

/* loads BINARY and instantiates it; argv: BINARY RESOURCE_URI GUID VR..., argc of them */
static int open_fmu(fmu *f, int argc, char **argv) {
    void *lib = dlopen(argv[0], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", argv[0], dlerror());
        return 0;
    }
    f->instantiate = (Instantiate)symbol(lib, "fmi2Instantiate");
    f->setup = (SetupExperiment)symbol(lib, "fmi2SetupExperiment");
    f->enter = (Mode)symbol(lib, "fmi2EnterInitializationMode");
    f->exit_init = (Mode)symbol(lib, "fmi2ExitInitializationMode");
    f->terminate = (Mode)symbol(lib, "fmi2Terminate");
    f->do_step = (DoStep)symbol(lib, "fmi2DoStep");
    f->get_real = (GetReal)symbol(lib, "fmi2GetReal");
    f->free_instance = (FreeInstance)symbol(lib, "fmi2FreeInstance");
    f->nvr = (size_t)(argc - 3);
    if (f->nvr > 16) f->nvr = 16;
    for (size_t i = 0; i < f->nvr; i++) f->vr[i] = (fmi2ValueReference)strtoul(argv[3 + i], NULL, 10);
    static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    f->c = f->instantiate("c_host", fmi2CoSimulation, argv[2], argv[1], &callbacks, 0, 1);
    if (f->c == NULL) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed\n");
        return 0;
    }
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 8) {
        fprintf(stderr, "usage: %s LIBPYTHON BINARY RESOURCE_URI GUID STEP_SIZE STEPS VR... "
                        "[+ BINARY RESOURCE_URI GUID VR...]\n", argv[0]);
        return 2;
    }
    if (argv[1][0] != '-' && dlopen(argv[1], RTLD_NOW | RTLD_GLOBAL) == NULL) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", argv[1], dlerror());
        return 1;
    }
    double h = atof(argv[5]);
    int steps = atoi(argv[6]);
    /* the first FMU: BINARY URI GUID, then (after STEP_SIZE STEPS) its VRs up to "+" */
    int plus = 7;
    while (plus < argc && strcmp(argv[plus], "+") != 0) plus++;
    char *first[20];
    int nfirst = 0;
    first[nfirst++] = argv[2];
    first[nfirst++] = argv[3];
    first[nfirst++] = argv[4];
    for (int i = 7; i < plus && nfirst < 20; i++) first[nfirst++] = argv[i];
    fmu fmus[2];
    int n = 0;
    if (!open_fmu(&fmus[n++], nfirst, first)) return 1;
    if (plus < argc) {
        if (argc - plus - 1 < 4) {
            fprintf(stderr, "fmu_host: after + come BINARY RESOURCE_URI GUID VR...\n");
            return 2;
        }
        if (!open_fmu(&fmus[n++], argc - plus - 1, argv + plus + 1)) return 1;
    }
    int ok = 1;
    for (int j = 0; j < n; j++) {
        fmu *f = &fmus[j];
        ok = ok && check(f->setup(f->c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
        printf("before_init_status %d\n", (int)f->do_step(f->c, 0.0, h, 1));
        ok = ok && check(f->enter(f->c), "fmi2EnterInitializationMode") &&
             check(f->exit_init(f->c), "fmi2ExitInitializationMode");
    }
    for (int k = 0; ok && k <= steps; k++) {
        for (int j = 0; ok && j < n; j++) {
            fmu *f = &fmus[j];
            if (k > 0) ok = check(f->do_step(f->c, (k - 1) * h, h, 1), "fmi2DoStep");
            if (ok) ok = check(f->get_real(f->c, f->vr, f->nvr, f->values), "fmi2GetReal");
        }
        if (!ok) break;
        printf("%.17g", k * h);
        for (int j = 0; j < n; j++)
            for (size_t i = 0; i < fmus[j].nvr; i++) printf(" %.17g", fmus[j].values[i]);
        printf("\n");
    }
    for (int j = 0; j < n; j++) {
        if (ok) ok = check(fmus[j].terminate(fmus[j].c), "fmi2Terminate");
        fmus[j].free_instance(fmus[j].c);
    }
    printf(ok ? "done\n" : "failed\n");
    fflush(stdout);
    return ok ? 0 : 1;
}
