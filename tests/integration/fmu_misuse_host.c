/* A C host that misuses the solid FMU on purpose, one scenario per run (tests/integration/test_fmu_misuse.py
 * compiles and runs it, each scenario in its own process, so that a crash of the host fails only its test).
 *
 *   fmu_misuse_host LIBPYTHON BINARY RESOURCE_URI GUID SCENARIO OUTPUT_VR PARAMETER_VR UNKNOWN_VR
 *
 * LIBPYTHON, BINARY, RESOURCE_URI, GUID as for fmu_host.c; OUTPUT_VR a real output, PARAMETER_VR a fixed
 * parameter, UNKNOWN_VR a value reference that is no variable. Scenarios:
 *   double_free        free an initialised instance twice
 *   call_after_free    every kind of call on a freed instance
 *   step_after_terminate, set_output, set_unknown, set_parameter_late, long_step, wrong_guid, state_twice_freed,
 *   bad_parameter (a parameter value the case rejects, set in initialisation mode)
 * Output: one line "LABEL STATUS" per call (STATUS the fmi2Status as a number, or "null" / "handle" for
 * fmi2Instantiate), then "survived"; the FMU's log messages go to stderr as "[INSTANCE status S] MESSAGE".
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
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

static struct {
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                 fmi2Boolean, fmi2Boolean);
    void (*free_instance)(fmi2Component);
    fmi2Status (*setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*enter)(fmi2Component);
    fmi2Status (*exit_init)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*reset)(fmi2Component);
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
    fmi2Status (*get_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*set_state)(fmi2Component, fmi2FMUstate);
    fmi2Status (*free_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*debug_logging)(fmi2Component, fmi2Boolean, size_t, const fmi2String *);
    fmi2Status (*cancel_step)(fmi2Component);
} fmi;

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
        fprintf(stderr, "fmu_misuse_host: %s not found: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}

static void show(const char *label, fmi2Status s) {
    printf("%s %d\n", label, (int)s);
    fflush(stdout);
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
static const char *resources, *guid;

static fmi2Component instantiate(const char *name) {
    fmi2Component c = fmi.instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, 0, 1);
    printf("instantiate %s\n", c == NULL ? "null" : "handle");
    fflush(stdout);
    return c;
}

static fmi2Component initialised(void) {
    fmi2Component c = instantiate("misuse");
    if (c == NULL) exit(1);
    show("setup", fmi.setup(c, 0, 0.0, 0.0, 0, 0.0));
    show("enter", fmi.enter(c));
    show("exit", fmi.exit_init(c));
    return c;
}

int main(int argc, char **argv) {
    if (argc != 9) {
        fprintf(stderr, "usage: %s LIBPYTHON BINARY RESOURCE_URI GUID SCENARIO OUTPUT_VR PARAMETER_VR UNKNOWN_VR\n",
                argv[0]);
        return 2;
    }
    if (argv[1][0] != '-' && dlopen(argv[1], RTLD_NOW | RTLD_GLOBAL) == NULL) {
        fprintf(stderr, "fmu_misuse_host: cannot load %s: %s\n", argv[1], dlerror());
        return 1;
    }
    void *lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmu_misuse_host: cannot load %s: %s\n", argv[2], dlerror());
        return 1;
    }
    *(void **)&fmi.instantiate = symbol(lib, "fmi2Instantiate");
    *(void **)&fmi.free_instance = symbol(lib, "fmi2FreeInstance");
    *(void **)&fmi.setup = symbol(lib, "fmi2SetupExperiment");
    *(void **)&fmi.enter = symbol(lib, "fmi2EnterInitializationMode");
    *(void **)&fmi.exit_init = symbol(lib, "fmi2ExitInitializationMode");
    *(void **)&fmi.terminate = symbol(lib, "fmi2Terminate");
    *(void **)&fmi.reset = symbol(lib, "fmi2Reset");
    *(void **)&fmi.do_step = symbol(lib, "fmi2DoStep");
    *(void **)&fmi.get_real = symbol(lib, "fmi2GetReal");
    *(void **)&fmi.set_real = symbol(lib, "fmi2SetReal");
    *(void **)&fmi.get_state = symbol(lib, "fmi2GetFMUstate");
    *(void **)&fmi.set_state = symbol(lib, "fmi2SetFMUstate");
    *(void **)&fmi.free_state = symbol(lib, "fmi2FreeFMUstate");
    *(void **)&fmi.debug_logging = symbol(lib, "fmi2SetDebugLogging");
    *(void **)&fmi.cancel_step = symbol(lib, "fmi2CancelStep");
    resources = argv[3];
    guid = argv[4];
    const char *scenario = argv[5];
    fmi2ValueReference output = (fmi2ValueReference)strtoul(argv[6], NULL, 10);
    fmi2ValueReference parameter = (fmi2ValueReference)strtoul(argv[7], NULL, 10);
    fmi2ValueReference unknown = (fmi2ValueReference)strtoul(argv[8], NULL, 10);
    fmi2Real value = 1.0;
    fmi2FMUstate state = NULL;

    if (strcmp(scenario, "double_free") == 0) {
        fmi2Component c = initialised();
        show("step", fmi.do_step(c, 0.0, 0.0005, 1));
        show("terminate", fmi.terminate(c));
        fmi.free_instance(c);
        printf("freed once\n");
        fmi.free_instance(c);
        printf("freed twice\n");
    } else if (strcmp(scenario, "call_after_free") == 0) {
        fmi2Component c = initialised();
        show("get_state", fmi.get_state(c, &state));
        fmi.free_instance(c);
        show("step_after_free", fmi.do_step(c, 0.0, 0.0005, 1));
        show("get_real_after_free", fmi.get_real(c, &output, 1, &value));
        show("set_real_after_free", fmi.set_real(c, &parameter, 1, &value));
        show("setup_after_free", fmi.setup(c, 0, 0.0, 0.0, 0, 0.0));
        show("enter_after_free", fmi.enter(c));
        show("terminate_after_free", fmi.terminate(c));
        show("reset_after_free", fmi.reset(c));
        show("set_state_after_free", fmi.set_state(c, state));
        show("free_state_after_free", fmi.free_state(c, &state));
        show("debug_logging_after_free", fmi.debug_logging(c, 1, 0, NULL));
        show("cancel_after_free", fmi.cancel_step(c));
        /* a new instance is not reached through the old handle */
        fmi2Component d = initialised();
        show("step_new", fmi.do_step(d, 0.0, 0.0005, 1));
        show("step_old_after_new", fmi.do_step(c, 0.0005, 0.0005, 1));
        show("terminate_new", fmi.terminate(d));
        fmi.free_instance(d);
    } else if (strcmp(scenario, "step_after_terminate") == 0) {
        fmi2Component c = initialised();
        show("step", fmi.do_step(c, 0.0, 0.0005, 1));
        show("terminate", fmi.terminate(c));
        show("step_after_terminate", fmi.do_step(c, 0.0005, 0.0005, 1));
        show("get_real_after_terminate", fmi.get_real(c, &output, 1, &value));
        show("terminate_again", fmi.terminate(c));
        fmi.free_instance(c);
    } else if (strcmp(scenario, "set_output") == 0) {
        fmi2Component c = initialised();
        show("set_output", fmi.set_real(c, &output, 1, &value));
        show("step", fmi.do_step(c, 0.0, 0.0005, 1));
        fmi.free_instance(c);
    } else if (strcmp(scenario, "set_unknown") == 0) {
        fmi2Component c = initialised();
        show("set_unknown", fmi.set_real(c, &unknown, 1, &value));
        show("get_unknown", fmi.get_real(c, &unknown, 1, &value));
        printf("get_unknown_value %s\n", isnan(value) ? "nan" : "number");
        show("step", fmi.do_step(c, 0.0, 0.0005, 1));
        fmi.free_instance(c);
    } else if (strcmp(scenario, "set_parameter_late") == 0) {
        fmi2Component c = initialised();
        show("set_parameter_after_init", fmi.set_real(c, &parameter, 1, &value));
        fmi.free_instance(c);
    } else if (strcmp(scenario, "long_step") == 0) {
        fmi2Component c = initialised();
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        show("long_step", fmi.do_step(c, 0.0, 1e6, 1));
        clock_gettime(CLOCK_MONOTONIC, &t1);
        printf("long_step_seconds %.3f\n", (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
        show("step", fmi.do_step(c, 0.0, 0.0005, 1));
        fmi.free_instance(c);
    } else if (strcmp(scenario, "wrong_guid") == 0) {
        guid = "{00000000-0000-0000-0000-000000000000}";
        fmi2Component c = instantiate("wrong_guid");
        fmi.free_instance(c); /* NULL: ignored */
    } else if (strcmp(scenario, "state_twice_freed") == 0) {
        fmi2Component c = initialised();
        show("get_state", fmi.get_state(c, &state));
        fmi2FMUstate copy = state;
        show("free_state", fmi.free_state(c, &state));
        show("free_state_again", fmi.free_state(c, &copy));
        show("set_freed_state", fmi.set_state(c, copy));
        show("step", fmi.do_step(c, 0.0, 0.0005, 1));
        fmi.free_instance(c);
    } else if (strcmp(scenario, "bad_parameter") == 0) {
        /* a parameter value the case rejects (NaN) set in initialisation mode: the solid cannot be built */
        fmi2Component c = instantiate("bad_parameter");
        if (c == NULL) return 1;
        show("setup", fmi.setup(c, 0, 0.0, 0.0, 0, 0.0));
        show("enter", fmi.enter(c));
        value = NAN;
        show("set_parameter", fmi.set_real(c, &parameter, 1, &value));
        show("exit", fmi.exit_init(c));
        show("step", fmi.do_step(c, 0.0, 0.0005, 1));
        fmi.free_instance(c);
    } else {
        fprintf(stderr, "fmu_misuse_host: unknown scenario %s\n", scenario);
        return 2;
    }
    printf("survived\n");
    fflush(stdout);
    return 0;
}
