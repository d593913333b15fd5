/* A minimal non-Python FMI 2.0 co-simulation host for the solid FMU (tests/test_fmu.py compiles and runs it).
 *
 *   fmu_host LIBPYTHON BINARY RESOURCE_URI GUID STEP_SIZE STEPS VR...
 *
 * LIBPYTHON  the shared Python library to load first with RTLD_GLOBAL (the FMU's binary, made by pythonfmu,
 *            leaves the Python C API symbols to the host), or "-" when the host already has it (LD_PRELOAD)
 * BINARY     binaries/linux64/<modelIdentifier>.so of the extracted FMU
 * RESOURCE_URI file:///.../resources of the extracted FMU
 * GUID       the guid of modelDescription.xml
 * STEP_SIZE, STEPS  communication step [s] and number of steps from t = 0
 * VR...      value references of the real variables printed after initialisation and after every step
 *
 * Before initialising it calls fmi2DoStep once, which the FMU must refuse (fmi2Error) without harm. Output:
 * "before_init_status S", then one line "t v1 v2 ..." per communication point (%.17g), then "done".
 * Exit status 0 on success, 1 on a failed call (the FMU's log messages go to stderr).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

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

int main(int argc, char **argv) {
    if (argc < 8) {
        fprintf(stderr, "usage: %s LIBPYTHON BINARY RESOURCE_URI GUID STEP_SIZE STEPS VR...\n", argv[0]);
        return 2;
    }
    if (argv[1][0] != '-' && dlopen(argv[1], RTLD_NOW | RTLD_GLOBAL) == NULL) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", argv[1], dlerror());
        return 1;
    }
    void *lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", argv[2], dlerror());
        return 1;
    }
    Instantiate instantiate = (Instantiate)symbol(lib, "fmi2Instantiate");
    SetupExperiment setup = (SetupExperiment)symbol(lib, "fmi2SetupExperiment");
    Mode enter = (Mode)symbol(lib, "fmi2EnterInitializationMode");
    Mode exit_init = (Mode)symbol(lib, "fmi2ExitInitializationMode");
    Mode terminate = (Mode)symbol(lib, "fmi2Terminate");
    DoStep do_step = (DoStep)symbol(lib, "fmi2DoStep");
    GetReal get_real = (GetReal)symbol(lib, "fmi2GetReal");
    FreeInstance free_instance = (FreeInstance)symbol(lib, "fmi2FreeInstance");

    double h = atof(argv[5]);
    int steps = atoi(argv[6]);
    size_t nvr = (size_t)(argc - 7);
    fmi2ValueReference *vr = malloc(nvr * sizeof *vr);
    fmi2Real *values = malloc(nvr * sizeof *values);
    for (size_t i = 0; i < nvr; i++) vr[i] = (fmi2ValueReference)strtoul(argv[7 + i], NULL, 10);

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", fmi2CoSimulation, argv[4], argv[3], &callbacks, 0, 1);
    if (c == NULL) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed\n");
        return 1;
    }
    int ok = check(setup(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    printf("before_init_status %d\n", (int)do_step(c, 0.0, h, 1));
    ok = ok && check(enter(c), "fmi2EnterInitializationMode") && check(exit_init(c), "fmi2ExitInitializationMode");
    for (int k = 0; ok && k <= steps; k++) {
        if (k > 0) ok = check(do_step(c, (k - 1) * h, h, 1), "fmi2DoStep");
        if (ok) ok = check(get_real(c, vr, nvr, values), "fmi2GetReal");
        if (!ok) break;
        printf("%.17g", k * h);
        for (size_t i = 0; i < nvr; i++) printf(" %.17g", values[i]);
        printf("\n");
    }
    if (ok) ok = check(terminate(c), "fmi2Terminate");
    free_instance(c);
    free(vr);
    free(values);
    printf(ok ? "done\n" : "failed\n");
    fflush(stdout);
    return ok ? 0 : 1;
}
