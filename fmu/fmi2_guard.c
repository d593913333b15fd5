/* The solid FMU's binary (binaries/linux64/<modelIdentifier>.so): an FMI 2.0 co-simulation guard in front of
 * pythonfmu's native wrapper, which the FMU carries beside it as <modelIdentifier>.pythonfmu.so (the backend).
 *
 * Written for sphfsi (fmu/README.md, "The guard layer"); `sphfsi fmu build` compiles it with the machine's C
 * compiler and puts it in the FMU. It holds no physics and knows the model only through resources/fmi2_guard.txt,
 * a table written at build time from the model description (the GUID, every variable's value reference, type,
 * causality, variability, initial and name, the longest doStep, the value reference of the solid's time).
 *
 * What it does that the backend does not:
 *  - instances are handles (never reused), not pointers: a freed or unknown fmi2Component is looked up in a
 *    registry and refused (fmi2Error, or ignored by fmi2FreeInstance) instead of dereferenced, so a second
 *    fmi2FreeInstance or any call after it cannot crash the host; FMU states are handles in the same way;
 *  - the FMI 2.0 co-simulation state machine: a call that the standard does not allow in the instance's state
 *    (fmi2DoStep after fmi2Terminate or before fmi2ExitInitializationMode, ...) is refused with fmi2Error and a
 *    log line, and changes nothing;
 *  - value references: fmi2SetReal of an output, of an unknown value reference or of a fixed parameter after
 *    initialisation, fmi2GetReal of an unknown one, ... are refused with fmi2Error and a log line naming it;
 *  - fmi2Instantiate with another GUID than the model description's, or for model exchange, returns NULL;
 *  - fmi2DoStep with a step size that is not positive and finite, longer than the FMU's bound (the case's
 *    end time), or from another communication point than the instance's time, is refused with fmi2Error;
 *  - an error the slave logs during a call (e.g. parameters the case rejects) makes that call's status fmi2Error
 *    (pythonfmu 0.7 reports fmi2OK for it); a refused step stays fmi2Discard (the solid failed: its message);
 *  - after fmi2Fatal from the backend (a Python exception: pythonfmu has then released the instance's Python
 *    objects) nothing more is forwarded for that instance, not even fmi2FreeInstance (which would release them a
 *    second time); its memory is left;
 *  - log messages reach the host as literal text (logger(..., "%s", text)), so a '%' in a message or a path
 *    cannot be taken for a format; errors and warnings are always passed on, other messages when the host asked
 *    for debug logging (fmi2Instantiate's loggingOn, fmi2SetDebugLogging with its categories).
 *
 * Loading: the backend is loaded with dlopen (RTLD_NOW | RTLD_LOCAL) from this library's folder, or else from
 * <resources>/../binaries/linux64/, at the first fmi2Instantiate, and unloaded when this library is unloaded
 * with no live instance. The backend leaves the Python C API symbols to the host; a host without Python (a C or
 * Java master, a Modelica tool) gets them from here: start_python() loads the Python library recorded at build
 * time and starts the interpreter with the recorded module path before the backend is loaded.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

#define EXPORT __attribute__((visibility("default")))

/* ---- the FMI 2.0 types (as fmi2TypesPlatform.h and fmi2FunctionTypes.h of the standard define them) ---- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define GUARD_FILE "fmi2_guard.txt"
#define MAX_PATHS 8
#define BUNDLE_DIR "site-packages"   /* in the FMU's resources, written by sphfsi fmu build --bundle */
#define GUARD_FORMAT "sphfsi-fmi2-guard 1"

/* ---- the backend's functions (pythonfmu's wrapper exports every one of them) ------------------------------- */
#define BACKEND_FUNCTIONS(X)                                                                                        \
    X(fmi2Instantiate, fmi2Component,                                                                              \
      (fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean))      \
    X(fmi2FreeInstance, void, (fmi2Component))                                                                     \
    X(fmi2SetupExperiment, fmi2Status, (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real))    \
    X(fmi2EnterInitializationMode, fmi2Status, (fmi2Component))                                                    \
    X(fmi2ExitInitializationMode, fmi2Status, (fmi2Component))                                                     \
    X(fmi2Terminate, fmi2Status, (fmi2Component))                                                                  \
    X(fmi2Reset, fmi2Status, (fmi2Component))                                                                      \
    X(fmi2GetReal, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *))                    \
    X(fmi2GetInteger, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, fmi2Integer *))              \
    X(fmi2GetBoolean, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, fmi2Boolean *))              \
    X(fmi2GetString, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, fmi2String *))                \
    X(fmi2SetReal, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *))              \
    X(fmi2SetInteger, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *))        \
    X(fmi2SetBoolean, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2Boolean *))        \
    X(fmi2SetString, fmi2Status, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2String *))          \
    X(fmi2GetFMUstate, fmi2Status, (fmi2Component, fmi2FMUstate *))                                                \
    X(fmi2SetFMUstate, fmi2Status, (fmi2Component, fmi2FMUstate))                                                  \
    X(fmi2FreeFMUstate, fmi2Status, (fmi2Component, fmi2FMUstate *))                                               \
    X(fmi2SerializedFMUstateSize, fmi2Status, (fmi2Component, fmi2FMUstate, size_t *))                             \
    X(fmi2SerializeFMUstate, fmi2Status, (fmi2Component, fmi2FMUstate, fmi2Byte *, size_t))                        \
    X(fmi2DeSerializeFMUstate, fmi2Status, (fmi2Component, const fmi2Byte *, size_t, fmi2FMUstate *))             \
    X(fmi2DoStep, fmi2Status, (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))                                    \
    X(fmi2GetStatus, fmi2Status, (fmi2Component, const fmi2StatusKind, fmi2Status *))                              \
    X(fmi2GetRealStatus, fmi2Status, (fmi2Component, const fmi2StatusKind, fmi2Real *))                            \
    X(fmi2GetIntegerStatus, fmi2Status, (fmi2Component, const fmi2StatusKind, fmi2Integer *))                      \
    X(fmi2GetBooleanStatus, fmi2Status, (fmi2Component, const fmi2StatusKind, fmi2Boolean *))                      \
    X(fmi2GetStringStatus, fmi2Status, (fmi2Component, const fmi2StatusKind, fmi2String *))

static struct {
    void *handle;
#define DECLARE(name, ret, args) ret(*name) args;
    BACKEND_FUNCTIONS(DECLARE)
#undef DECLARE
} backend;

/* ---- the state machine of FMI 2.0 co-simulation (section 4.2.4 of the standard) -------------------------- */
enum {
    INSTANTIATED = 1 << 0,
    INIT_MODE = 1 << 1,
    STEP_COMPLETE = 1 << 2,
    STEP_IN_PROGRESS = 1 << 3, /* never entered: doStep is synchronous */
    STEP_FAILED = 1 << 4,
    STEP_CANCELED = 1 << 5,    /* never entered */
    TERMINATED = 1 << 6,
    ERROR_STATE = 1 << 7,
    FATAL_STATE = 1 << 8,
};
/* in which states each call is allowed (the standard's table of the calling sequence) */
#define ANY_LIVE (INSTANTIATED | INIT_MODE | STEP_COMPLETE | STEP_IN_PROGRESS | STEP_FAILED | STEP_CANCELED | \
                  TERMINATED | ERROR_STATE)
#define MASK_FREE (INSTANTIATED | INIT_MODE | STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED | ERROR_STATE)
#define MASK_GET (INIT_MODE | STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED | ERROR_STATE)
#define MASK_SET (INSTANTIATED | INIT_MODE | STEP_COMPLETE)
#define MASK_STATE MASK_FREE
#define MASK_TERMINATE (STEP_COMPLETE | STEP_FAILED)
#define MASK_STATUS (STEP_COMPLETE | STEP_IN_PROGRESS | STEP_FAILED | TERMINATED)

static const char *state_name(int s) {
    switch (s) {
    case INSTANTIATED: return "instantiated";
    case INIT_MODE: return "initialization mode";
    case STEP_COMPLETE: return "stepComplete";
    case STEP_IN_PROGRESS: return "stepInProgress";
    case STEP_FAILED: return "stepFailed (after a discarded step)";
    case STEP_CANCELED: return "stepCanceled";
    case TERMINATED: return "terminated";
    case ERROR_STATE: return "error";
    case FATAL_STATE: return "fatal";
    }
    return "unknown";
}

static void states_text(int mask, char *out, size_t size) {
    size_t used = 0;
    out[0] = '\0';
    for (int s = 1; s <= FATAL_STATE; s <<= 1) {
        if (mask & s) {
            int n = snprintf(out + used, size - used, "%s%s", used ? ", " : "", state_name(s));
            if (n < 0 || (size_t)n >= size - used) return;
            used += (size_t)n;
        }
    }
}

/* ---- the model, as resources/fmi2_guard.txt gives it --------------------------------------------------------- */
enum { T_NONE, T_REAL, T_INTEGER, T_BOOLEAN, T_STRING };
static const char *const TYPE_NAMES[] = {"no", "Real", "Integer", "Boolean", "String"};

typedef struct {
    unsigned char type;
    char causality[20];
    char variability[12];
    char initial[12];
    char *name;
} variable;

typedef struct {
    char guid[128];
    char backend[256];
    double max_step;
    fmi2ValueReference time_vr;
    size_t n;          /* value references 0 .. n-1 */
    variable *vars;    /* indexed by value reference; type T_NONE: no such variable */
    size_t n_inputs;   /* for messages */
    fmi2ValueReference first_input, last_input;
    /* the Python this FMU was built with (python_runtime below); empty: the host provides it */
    char python_library[PATH_MAX];   /* its shared library, absolute */
    char python_soname[64];          /* its soname, for the same Python installed elsewhere */
    char python_version[16];         /* its "major.minor": the backend is built against that C API */
    char python_home[PATH_MAX];      /* its prefix (PYTHONHOME) */
    char python_stdlib[PATH_MAX];    /* its standard library: checked before the interpreter starts */
    char python_path[MAX_PATHS][PATH_MAX];   /* site directories added to sys.path (the build's environment) */
    int n_python_path;
    int bundled;                     /* the FMU carries its packages: <resources>/site-packages first */
} model;

static void free_model(model *m) {
    if (m->vars != NULL) {
        for (size_t i = 0; i < m->n; i++) free(m->vars[i].name);
        free(m->vars);
    }
    free(m);
}

static int type_code(const char *word) {
    for (int t = T_REAL; t <= T_STRING; t++)
        if (strcasecmp(word, TYPE_NAMES[t]) == 0) return t;
    return T_NONE;
}

/* reads the table; on failure returns NULL with the reason in err */
static model *read_model(const char *path, char *err, size_t err_size) {
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        snprintf(err, err_size, "cannot open %s (the FMU's guard table, written by sphfsi fmu build)", path);
        return NULL;
    }
    model *m = calloc(1, sizeof *m);
    char line[4096];
    int lineno = 0, have_guid = 0, have_step = 0, have_time = 0, have_backend = 0;
    const char *why = NULL;
    m->max_step = NAN;
    m->first_input = UINT_MAX;
    while (why == NULL && fgets(line, sizeof line, f) != NULL) {
        lineno++;
        line[strcspn(line, "\r\n")] = '\0';
        if (lineno == 1) {
            if (strcmp(line, GUARD_FORMAT) != 0) why = "not a guard table of this version (first line)";
            continue;
        }
        char key[32];
        int used = 0;
        if (line[0] == '\0' || sscanf(line, "%31s %n", key, &used) < 1) continue;
        const char *rest = line + used;
        if (strcmp(key, "guid") == 0) {
            have_guid = snprintf(m->guid, sizeof m->guid, "%s", rest) < (int)sizeof m->guid;
            if (!have_guid) why = "GUID too long";
        } else if (strcmp(key, "backend") == 0) {
            have_backend = rest[0] != '\0' && strchr(rest, '/') == NULL &&
                           snprintf(m->backend, sizeof m->backend, "%s", rest) < (int)sizeof m->backend;
            if (!have_backend) why = "bad backend file name";
        } else if (strcmp(key, "max_step_size") == 0) {
            char *end;
            m->max_step = strtod(rest, &end);
            have_step = end != rest && isfinite(m->max_step) && m->max_step > 0;
            if (!have_step) why = "max_step_size is not a positive number";
        } else if (strcmp(key, "python_library") == 0 || strcmp(key, "python_home") == 0 ||
                   strcmp(key, "python_stdlib") == 0) {
            char *into = strcmp(key, "python_library") == 0 ? m->python_library
                       : strcmp(key, "python_home") == 0 ? m->python_home : m->python_stdlib;
            if (rest[0] != '/' || snprintf(into, PATH_MAX, "%s", rest) >= PATH_MAX)
                why = "a python_library, python_home or python_stdlib path must be absolute (and shorter)";
        } else if (strcmp(key, "python_version") == 0) {
            if (rest[0] == '\0' || strchr(rest, ' ') != NULL ||
                snprintf(m->python_version, sizeof m->python_version, "%s", rest) >= (int)sizeof m->python_version)
                why = "bad python_version (major.minor)";
        } else if (strcmp(key, "python_soname") == 0) {
            if (rest[0] == '\0' || strchr(rest, '/') != NULL ||
                snprintf(m->python_soname, sizeof m->python_soname, "%s", rest) >= (int)sizeof m->python_soname)
                why = "python_soname must be a bare file name";
        } else if (strcmp(key, "python_path") == 0) {
            if (m->n_python_path >= MAX_PATHS || rest[0] != '/' ||
                snprintf(m->python_path[m->n_python_path], PATH_MAX, "%s", rest) >= PATH_MAX)
                why = "bad python_path (absolute, at most 8 of them)";
            else
                m->n_python_path++;
        } else if (strcmp(key, "bundled") == 0) {
            m->bundled = strcmp(rest, "1") == 0;
        } else if (strcmp(key, "time_vr") == 0) {
            have_time = sscanf(rest, "%u", &m->time_vr) == 1;
            if (!have_time) why = "bad time_vr";
        } else if (strcmp(key, "variables") == 0) {
            unsigned long n;
            if (m->vars != NULL || sscanf(rest, "%lu", &n) != 1 || n > 100000000ul) {
                why = "bad variables count";
            } else {
                m->n = (size_t)n;
                m->vars = calloc(n ? n : 1, sizeof *m->vars);
            }
        } else if (strcmp(key, "var") == 0) {
            unsigned int vr;
            char type[12], causality[20], variability[12], initial[12];
            int name_at = 0;
            if (m->vars == NULL || sscanf(rest, "%u %11s %19s %11s %11s %n", &vr, type, causality, variability,
                                          initial, &name_at) < 5 || name_at == 0) {
                why = "bad variable line (or before the variables count)";
            } else if (vr >= m->n || m->vars[vr].type != T_NONE || type_code(type) == T_NONE) {
                why = "value reference out of range, repeated, or of an unknown type";
            } else {
                variable *v = &m->vars[vr];
                v->type = (unsigned char)type_code(type);
                snprintf(v->causality, sizeof v->causality, "%s", causality);
                snprintf(v->variability, sizeof v->variability, "%s", variability);
                snprintf(v->initial, sizeof v->initial, "%s", initial);
                v->name = strdup(rest + name_at);
                if (strcmp(causality, "input") == 0) {
                    m->n_inputs++;
                    if (vr < m->first_input) m->first_input = vr;
                    if (vr > m->last_input) m->last_input = vr;
                }
            }
        }
    }
    fclose(f);
    if (why == NULL && lineno == 0) why = "empty";
    if (why == NULL && !(have_guid && have_backend && have_step && have_time && m->vars != NULL))
        why = "incomplete (guid, backend, max_step_size, time_vr and variables are all needed)";
    if (why == NULL && (m->time_vr >= m->n || m->vars[m->time_vr].type != T_REAL)) why = "time_vr is no Real";
    if (why != NULL) {
        snprintf(err, err_size, "%s: line %d: %s", path, lineno, why);
        free_model(m);
        return NULL;
    }
    return m;
}

/* ---- instances and FMU states: handles in a registry ----------------------------------------------------- */
typedef struct saved {
    struct saved *next;
    uintptr_t handle;
    fmi2FMUstate real;
} saved;

typedef struct instance {
    struct instance *next;
    uintptr_t handle;
    fmi2Component real;           /* the backend's instance */
    fmi2CallbackFunctions host;   /* the host's callbacks (copied) */
    fmi2CallbackFunctions own;    /* given to the backend: its messages come through backend_logger */
    char *name;
    model *model;
    int state;
    int logging_on;               /* the host's debug logging */
    char **categories;            /* and its categories (none: all) */
    size_t n_categories;
    const char *call;             /* the call in progress on this instance, or NULL */
    int free_requested;           /* fmi2FreeInstance came during a call: done when the call returns */
    int errors_logged;            /* messages of status >= fmi2Error the backend logged in the current call */
    double start;                 /* fmi2SetupExperiment's start time */
    double time;                  /* the communication point the next doStep must start from */
    saved *states;
} instance;

static pthread_mutex_t registry = PTHREAD_MUTEX_INITIALIZER;
static instance *live;            /* every instance not yet freed */
static uint64_t last_id;          /* handles are never reused */
static char own_dir[PATH_MAX];    /* this library's folder */

#define INSTANCE_TAG ((uintptr_t)0x5F46000000000000ull)
#define STATE_TAG ((uintptr_t)0x5F53000000000000ull)

static uintptr_t new_handle(uintptr_t tag) { /* under the registry lock */
    return tag | (uintptr_t)(++last_id << 4);
}

static instance *find(fmi2Component c) { /* under the registry lock */
    for (instance *in = live; in != NULL; in = in->next)
        if (in->handle == (uintptr_t)c) return in;
    return NULL;
}

static const char *category_of(fmi2Status s) {
    switch (s) {
    case fmi2OK: return "logAll";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static int wanted(const instance *in, fmi2Status s, fmi2String category) {
    if (s >= fmi2Warning) return 1; /* warnings and errors always reach the host */
    if (!in->logging_on) return 0;
    if (in->n_categories == 0) return 1;
    for (size_t i = 0; i < in->n_categories; i++)
        if (category != NULL && strcmp(in->categories[i], category) == 0) return 1;
    return 0;
}

static void pass_on(instance *in, fmi2String name, fmi2Status s, fmi2String category, const char *text) {
    if (in->host.logger != NULL && wanted(in, s, category))
        in->host.logger(in->host.componentEnvironment, name ? name : in->name, s, category, "%s", text);
}

/* a message of this layer about an instance */
static void say(instance *in, fmi2Status s, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void say(instance *in, fmi2Status s, const char *fmt, ...) {
    char text[2048];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    pass_on(in, NULL, s, category_of(s), text);
}

/* the backend's logger: its message is literal text (pythonfmu passes no format arguments) */
static void backend_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status s, fmi2String category,
                           fmi2String message, ...) {
    instance *in = env;
    if (in == NULL) return;
    if (s >= fmi2Error) in->errors_logged++;
    pass_on(in, name, s, category, message ? message : "");
}

static void destroy(instance *in) { /* not in the registry any more */
    if (in->real != NULL && in->state != FATAL_STATE) {
        for (saved *st = in->states; st != NULL; st = st->next) backend.fmi2FreeFMUstate(in->real, &st->real);
        backend.fmi2FreeInstance(in->real);
    }
    /* after fmi2Fatal the backend's instance is left: pythonfmu has already released its Python objects, and
       freeing the instance would release them again */
    while (in->states != NULL) {
        saved *st = in->states;
        in->states = st->next;
        free(st);
    }
    for (size_t i = 0; i < in->n_categories; i++) free(in->categories[i]);
    free(in->categories);
    if (in->model != NULL) free_model(in->model);
    free(in->name);
    free(in);
}

static void leave(instance *in) { /* the call on `in` is over; `in` may be gone afterwards */
    pthread_mutex_lock(&registry);
    in->call = NULL;
    int free_now = in->free_requested;
    if (free_now) {
        instance **p = &live;
        while (*p != NULL && *p != in) p = &(*p)->next;
        if (*p == in) *p = in->next;
    }
    pthread_mutex_unlock(&registry);
    if (free_now) destroy(in);
}

/* what to tell a host that called in the wrong state */
static const char *hint(int state) {
    switch (state) {
    case INSTANTIATED: return " (the instance is not initialised: fmi2EnterInitializationMode and "
                              "fmi2ExitInitializationMode come first)";
    case INIT_MODE: return " (the instance is in initialisation mode: fmi2ExitInitializationMode has not succeeded)";
    case STEP_FAILED: return " (the last doStep was discarded: restore a state with fmi2SetFMUstate, or fmi2Reset)";
    case TERMINATED: return " (the instance was terminated: fmi2Reset it or free it)";
    case ERROR_STATE: return " (an earlier call failed with fmi2Error: restore a state with fmi2SetFMUstate, or "
                             "fmi2Reset)";
    case FATAL_STATE: return " (an earlier call failed with fmi2Fatal: the instance can only be freed)";
    }
    return "";
}

/* Starts call `call` on instance c if it is live, idle, and in one of the states `mask`; otherwise logs why (when
   there is an instance to log for) and returns NULL, and the caller returns fmi2Error: the call had no effect. */
static instance *begin(fmi2Component c, const char *call, int mask) {
    pthread_mutex_lock(&registry);
    instance *in = find(c);
    const char *busy = NULL;
    if (in != NULL) {
        if (in->call != NULL) busy = in->call;
        else in->call = call;
    }
    pthread_mutex_unlock(&registry);
    if (in == NULL) return NULL; /* freed or never ours: no logger to use, nothing to touch */
    if (busy != NULL) {
        say(in, fmi2Error, "%s: called while %s on this instance has not returned (calls on one instance must "
                           "not overlap); refused", call, busy);
        return NULL;
    }
    if (!(in->state & mask)) {
        char allowed[512];
        states_text(mask, allowed, sizeof allowed);
        say(in, fmi2Error, "%s is not allowed in state %s%s; FMI 2.0 allows it in: %s. Refused, nothing changed",
            call, state_name(in->state), hint(in->state), allowed);
        leave(in);
        return NULL;
    }
    in->errors_logged = 0;
    return in;
}

/* a call refused after begin(): nothing was forwarded, nothing changed */
static fmi2Status refuse(instance *in) {
    leave(in);
    return fmi2Error;
}

/* The status of a forwarded call: fmi2Error and fmi2Fatal from the backend become the instance's state; with
   `escalate`, an error the slave logged makes a successful call's status fmi2Error (the state is kept). */
static fmi2Status outcome(instance *in, fmi2Status s, int escalate) {
    if (s == fmi2Pending) s = fmi2Error; /* the backend is synchronous */
    if (s == fmi2Fatal) in->state = FATAL_STATE;
    else if (s == fmi2Error) in->state = ERROR_STATE;
    else if (escalate && in->errors_logged > 0) s = fmi2Error;
    return s;
}

static fmi2Status done(instance *in, fmi2Status s) {
    leave(in);
    return s;
}

/* ---- loading the backend --------------------------------------------------------------------------------- */
__attribute__((constructor)) static void find_own_dir(void) {
    Dl_info info;
    char path[PATH_MAX];
    if (dladdr((void *)find_own_dir, &info) && info.dli_fname != NULL && realpath(info.dli_fname, path) != NULL) {
        char *slash = strrchr(path, '/');
        if (slash != NULL) {
            *slash = '\0';
            snprintf(own_dir, sizeof own_dir, "%s", path);
        }
    }
}

__attribute__((destructor)) static void unload_backend(void) {
    pthread_mutex_lock(&registry);
    if (backend.handle != NULL && live == NULL) {
        dlclose(backend.handle);
        backend.handle = NULL;
    }
    pthread_mutex_unlock(&registry);
}

/* ---- the Python runtime: found and started here when the host has none ----------------------------------- */
typedef int (*py_is_initialized)(void);
typedef void (*py_initialize_ex)(int);
typedef void (*py_set_home)(const wchar_t *);
typedef wchar_t *(*py_decode_locale)(const char *, size_t *);
typedef int (*py_run_string)(const char *);
typedef void *(*py_save_thread)(void);
typedef const char *(*py_get_version)(void);

/* The Python in the process (lib: its handle, or RTLD_DEFAULT) is the version the FMU was built for: pythonfmu's
   wrapper uses that version's C API, and another's would crash the host. 0, or -1 with err set. */
static int same_python(const model *m, void *lib, char *err, size_t err_size) {
    py_get_version version = (py_get_version)dlsym(lib, "Py_GetVersion");   /* callable before initialisation */
    if (m->python_version[0] == '\0' || version == NULL) return 0;
    const char *v = version();
    size_t n = strlen(m->python_version);
    if (strncmp(v, m->python_version, n) == 0 && (v[n] == '.' || v[n] == ' ' || v[n] == '+' || v[n] == '\0'))
        return 0;
    char shown[32];
    snprintf(shown, sizeof shown, "%.*s", (int)strcspn(v, " "), v);
    snprintf(err, err_size, "this FMU was built for Python %s, the Python in this process is %s: its backend "
             "cannot run on another version's C API (build the FMU with the host's Python)", m->python_version,
             shown);
    return -1;
}

static int is_dir(const char *path) {
    struct stat st;
    return path[0] != '\0' && stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

/* `path` as a Python expression that gives it back exactly, whatever it holds (quotes, backslashes, non-ASCII) */
static void python_literal(const char *path, char *out, size_t size) {
    size_t n = (size_t)snprintf(out, size, "bytes.fromhex('");
    for (const unsigned char *c = (const unsigned char *)path; *c != '\0' && n + 3 < size; c++)
        n += (size_t)snprintf(out + n, size - n, "%02x", *c);
    snprintf(out + n, size - n, "').decode('utf-8', 'surrogateescape')");
}

/* Makes sure an interpreter can run the backend. A host with Python running (fmpy, a Python program) is left
   alone. Otherwise the Python library is loaded with RTLD_GLOBAL (the one recorded at build time, else the same
   version by its soname) unless the host has loaded it, and the interpreter is started here: its home as recorded
   (unless PYTHONHOME is set), no signal handlers (the host's stay), the FMU's bundled packages first on sys.path
   and then the site directories of the environment it was built in; then the main thread's hold on the
   interpreter is released, so that pythonfmu's calls take it from any thread. Returns 0, or -1 with err set. */
static int start_python(const model *m, const char *resources, char *err, size_t err_size) {
    py_is_initialized is_initialized = (py_is_initialized)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized != NULL && is_initialized()) return same_python(m, RTLD_DEFAULT, err, err_size);
    void *lib = RTLD_DEFAULT;
    if (is_initialized == NULL) {
        if (m->python_library[0] == '\0') return 0; /* a table without it: the host must provide Python */
        lib = dlopen(m->python_library, RTLD_NOW | RTLD_GLOBAL);
        char why[1024];
        snprintf(why, sizeof why, "%s", lib == NULL ? dlerror() : "");
        if (lib == NULL && m->python_soname[0] != '\0') lib = dlopen(m->python_soname, RTLD_NOW | RTLD_GLOBAL);
        if (lib == NULL) {
            snprintf(err, err_size, "cannot load the Python library this FMU was built with: %s (and no %s on the "
                     "library path); the FMU needs that Python on this machine (sphfsi's fmu/README.md)", why,
                     m->python_soname[0] ? m->python_soname : "soname");
            return -1;
        }
        is_initialized = (py_is_initialized)dlsym(lib, "Py_IsInitialized");
    }
    if (same_python(m, lib, err, err_size) != 0) return -1;
    py_initialize_ex initialize = (py_initialize_ex)dlsym(lib, "Py_InitializeEx");
    py_set_home set_home = (py_set_home)dlsym(lib, "Py_SetPythonHome");
    py_decode_locale decode = (py_decode_locale)dlsym(lib, "Py_DecodeLocale");
    py_run_string run = (py_run_string)dlsym(lib, "PyRun_SimpleString");
    py_save_thread save_thread = (py_save_thread)dlsym(lib, "PyEval_SaveThread");
    if (is_initialized == NULL || initialize == NULL || run == NULL || save_thread == NULL || decode == NULL) {
        snprintf(err, err_size, "the Python library %s lacks the functions to start an interpreter",
                 m->python_library);
        return -1;
    }
    if (getenv("PYTHONHOME") == NULL && is_dir(m->python_home) && set_home != NULL) {
        /* a missing standard library would end the host's process inside Py_InitializeEx: refuse before */
        if (!is_dir(m->python_stdlib)) {
            snprintf(err, err_size, "the standard library of the Python this FMU was built with is not at %s "
                     "(set PYTHONHOME to the prefix of a Python %s)", m->python_stdlib, m->python_soname);
            return -1;
        }
        static wchar_t *home = NULL; /* Python keeps the pointer: it must outlive the interpreter */
        if (home == NULL) home = decode(m->python_home, NULL);
        if (home != NULL) set_home(home);
    }
    initialize(0);
    /* sys.path: the bundle first, then the build environment's site directories (with their .pth files: an
       editable install is found too) */
    static char code[MAX_PATHS * PATH_MAX * 2 + 8192], literal[PATH_MAX * 2 + 64]; /* under the registry lock */
    size_t n = (size_t)snprintf(code, sizeof code, "import site, sys\n");
    char bundle[PATH_MAX * 2];
    snprintf(bundle, sizeof bundle, "%s/%s", resources, BUNDLE_DIR);
    if (m->bundled && is_dir(bundle)) {
        python_literal(bundle, literal, sizeof literal);
        n += (size_t)snprintf(code + n, sizeof code - n, "sys.path.insert(0, %s)\n", literal);
    }
    for (int i = 0; i < m->n_python_path && n < sizeof code; i++) {
        python_literal(m->python_path[i], literal, sizeof literal);
        n += (size_t)snprintf(code + n, sizeof code - n, "site.addsitedir(%s)\n", literal);
    }
    int failed = n >= sizeof code ? -1 : run(code);
    save_thread();
    if (failed) {
        snprintf(err, err_size, "the FMU's Python could not set its module path (sys.path)");
        return -1;
    }
    return 0;
}

/* Loads the backend once (under the registry lock), after making sure it has an interpreter (start_python).
   Returns 0, or -1 with err set. */
static int load_backend(const model *m, const char *resources, char *err, size_t err_size) {
    if (backend.handle != NULL) return 0;
    if (start_python(m, resources, err, err_size) != 0) return -1;
    char candidates[2][PATH_MAX * 2];
    snprintf(candidates[0], sizeof candidates[0], "%s/%s", own_dir, m->backend);
    snprintf(candidates[1], sizeof candidates[1], "%s/../binaries/linux64/%s", resources, m->backend);
    void *h = NULL;
    char why[1024] = "not found";
    int missing = 1; /* every error so far was a missing file: a later, other error says more */
    for (int i = 0; i < 2 && h == NULL; i++) {
        if (i == 0 && own_dir[0] == '\0') continue;
        h = dlopen(candidates[i], RTLD_NOW | RTLD_LOCAL);
        if (h == NULL) {
            const char *e = dlerror();
            int is_missing = e == NULL || strstr(e, "No such file") != NULL;
            if (missing) snprintf(why, sizeof why, "%s", e ? e : "dlopen failed"); /* copied: dlerror's is reused */
            missing = missing && is_missing;
        }
    }
    if (h == NULL) {
        snprintf(err, err_size, "cannot load the FMU's Python backend %s: %s%s", m->backend, why,
                 strstr(why, "undefined symbol") == NULL ? "" : " (the Python C API is missing: the host must load "
                 "libpython with dlopen(..., RTLD_NOW | RTLD_GLOBAL) first, or be started with "
                 "LD_PRELOAD=/path/to/libpythonX.Y.so; sphfsi's fmu/README.md)");
        return -1;
    }
#define RESOLVE(name, ret, args)                                                                              \
    backend.name = (ret(*) args)dlsym(h, #name);                                                              \
    if (backend.name == NULL) {                                                                               \
        snprintf(err, err_size, "the FMU's Python backend %s has no %s", m->backend, #name);                  \
        dlclose(h);                                                                                            \
        return -1;                                                                                            \
    }
    BACKEND_FUNCTIONS(RESOLVE)
#undef RESOLVE
    backend.handle = h;
    return 0;
}

/* a file: URI (file:///p, file://localhost/p, file:/p; %XX decoded) as a path without a trailing slash */
static int uri_to_path(const char *uri, char *out, size_t size) {
    const char *p;
    if (uri == NULL) return -1;
    if (strncmp(uri, "file://localhost/", 17) == 0) p = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0) p = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0) p = uri + 5;
    else return -1;
    size_t n = 0;
    for (; *p != '\0'; p++) {
        int c = (unsigned char)*p;
        if (c == '%') {
            unsigned int x;
            if (sscanf(p + 1, "%2x", &x) != 1 || x == 0) return -1;
            c = (int)x;
            p += 2;
        }
        if (n + 1 >= size) return -1;
        out[n++] = (char)c;
    }
    while (n > 1 && out[n - 1] == '/') n--;
    out[n] = '\0';
    return n > 0 ? 0 : -1;
}

/* ---- FMI 2.0 functions ------------------------------------------------------------------------------------ */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }

EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static void instantiate_error(const fmi2CallbackFunctions *f, fmi2String name, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static void instantiate_error(const fmi2CallbackFunctions *f, fmi2String name, const char *fmt, ...) {
    char text[4096];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    if (f != NULL && f->logger != NULL)
        f->logger(f->componentEnvironment, name ? name : "", fmi2Error, "logStatusError", "%s", text);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    char resources[PATH_MAX], guard[PATH_MAX + 32], err[2 * PATH_MAX + 512];
    if (functions == NULL) return NULL; /* nothing to report the failure to */
    if (fmuType != fmi2CoSimulation) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: this FMU supports co-simulation only "
                          "(fmuType %d given); no instance", (int)fmuType);
        return NULL;
    }
    if (uri_to_path(fmuResourceLocation, resources, sizeof resources) != 0) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: fmuResourceLocation '%s' is no file: URI of "
                          "the FMU's resources folder; no instance", fmuResourceLocation ? fmuResourceLocation : "(null)");
        return NULL;
    }
    snprintf(guard, sizeof guard, "%s/%s", resources, GUARD_FILE);
    model *m = read_model(guard, err, sizeof err);
    if (m == NULL) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: %s; no instance", err);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, m->guid) != 0) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: GUID '%s' is not this FMU's ('%s': the model "
                          "description and the binary must come from one build); no instance",
                          fmuGUID ? fmuGUID : "(null)", m->guid);
        free_model(m);
        return NULL;
    }
    pthread_mutex_lock(&registry);
    int loaded = load_backend(m, resources, err, sizeof err);
    pthread_mutex_unlock(&registry);
    if (loaded != 0) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: %s; no instance", err);
        free_model(m);
        return NULL;
    }
    instance *in = calloc(1, sizeof *in);
    in->host = *functions;
    in->own = *functions;
    in->own.logger = backend_logger;
    in->own.componentEnvironment = in;
    in->name = strdup(instanceName ? instanceName : "");
    in->model = m;
    in->state = INSTANTIATED;
    in->logging_on = loggingOn == fmi2True;
    in->call = "fmi2Instantiate";
    /* the backend always logs (so that its errors are seen here); the host's wish is applied in pass_on */
    in->real = backend.fmi2Instantiate(in->name, fmuType, fmuGUID, fmuResourceLocation, &in->own, visible, fmi2True);
    if (in->real == NULL) { /* the backend has logged why */
        free_model(m);
        free(in->name);
        free(in);
        return NULL;
    }
    in->call = NULL;
    pthread_mutex_lock(&registry);
    in->handle = new_handle(INSTANCE_TAG);
    in->next = live;
    live = in;
    pthread_mutex_unlock(&registry);
    return (fmi2Component)in->handle;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    pthread_mutex_lock(&registry);
    instance *in = find(c);
    if (in != NULL) {
        if (in->call != NULL) {
            in->free_requested = 1; /* from inside a call (its logger): freed when that call returns */
            in = NULL;
        } else {
            instance **p = &live;
            while (*p != in) p = &(*p)->next;
            *p = in->next;
        }
    }
    pthread_mutex_unlock(&registry);
    if (in != NULL) destroy(in); /* an unknown or already freed instance: nothing to do */
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[]) {
    instance *in = begin(c, "fmi2SetDebugLogging", ANY_LIVE);
    if (in == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        say(in, fmi2Error, "fmi2SetDebugLogging: %zu categories but no array of them; refused", nCategories);
        return refuse(in);
    }
    for (size_t i = 0; i < in->n_categories; i++) free(in->categories[i]);
    free(in->categories);
    in->categories = NULL;
    in->n_categories = 0;
    if (nCategories > 0) {
        in->categories = calloc(nCategories, sizeof *in->categories);
        for (size_t i = 0; i < nCategories; i++)
            if (categories[i] != NULL) in->categories[in->n_categories++] = strdup(categories[i]);
    }
    in->logging_on = loggingOn == fmi2True;
    return done(in, fmi2OK);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    instance *in = begin(c, "fmi2SetupExperiment", INSTANTIATED);
    if (in == NULL) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        say(in, fmi2Error, "fmi2SetupExperiment: start time %g s, stop time %g s: the start time must be finite and "
            "not after the stop time; refused", startTime, stopTime);
        return refuse(in);
    }
    fmi2Status s = outcome(in, backend.fmi2SetupExperiment(in->real, toleranceDefined, tolerance, startTime,
                                                           stopTimeDefined, stopTime), 1);
    if (s <= fmi2Warning) in->start = startTime;
    return done(in, s);
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    instance *in = begin(c, "fmi2EnterInitializationMode", INSTANTIATED);
    if (in == NULL) return fmi2Error;
    fmi2Status s = outcome(in, backend.fmi2EnterInitializationMode(in->real), 1);
    if (s <= fmi2Warning) in->state = INIT_MODE;
    return done(in, s);
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    instance *in = begin(c, "fmi2ExitInitializationMode", INIT_MODE);
    if (in == NULL) return fmi2Error;
    fmi2Status s = outcome(in, backend.fmi2ExitInitializationMode(in->real), 1);
    if (s <= fmi2Warning) {
        in->state = STEP_COMPLETE;
        in->time = in->start;
    }
    return done(in, s);
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    instance *in = begin(c, "fmi2Terminate", MASK_TERMINATE);
    if (in == NULL) return fmi2Error;
    fmi2Status s = outcome(in, backend.fmi2Terminate(in->real), 1);
    if (s <= fmi2Warning) in->state = TERMINATED;
    return done(in, s);
}

EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    instance *in = begin(c, "fmi2Reset", MASK_FREE);
    if (in == NULL) return fmi2Error;
    fmi2Status s = outcome(in, backend.fmi2Reset(in->real), 1);
    if (s <= fmi2Warning) {
        in->state = INSTANTIATED;
        in->start = in->time = 0.0;
    }
    return done(in, s);
}

/* ---- values ---------------------------------------------------------------------------------------------- */
static void input_range(const model *m, char *out, size_t size) {
    if (m->n_inputs == 0) snprintf(out, size, "this FMU has no inputs");
    else snprintf(out, size, "its %zu inputs are value references %u..%u", m->n_inputs, m->first_input,
                  m->last_input);
}

/* why variable vr cannot be read (get) or written (set) as `type` in the instance's state, or NULL */
static const char *unfit(const instance *in, fmi2ValueReference vr, int type, int set, char *why, size_t size) {
    const model *m = in->model;
    char inputs[128];
    if (vr >= m->n || m->vars[vr].type == T_NONE) {
        input_range(m, inputs, sizeof inputs);
        snprintf(why, size, "value reference %u is no variable of this FMU (it has value references 0..%zu; %s)",
                 vr, m->n - 1, inputs);
        return why;
    }
    const variable *v = &m->vars[vr];
    if (v->type != type) {
        snprintf(why, size, "value reference %u (%s) is %s %s variable, not %s", vr, v->name,
                 v->type == T_INTEGER ? "an" : "a", TYPE_NAMES[v->type], TYPE_NAMES[type]);
        return why;
    }
    if (!set) return NULL;
    if (strcmp(v->variability, "constant") == 0) {
        snprintf(why, size, "value reference %u (%s) is a constant", vr, v->name);
        return why;
    }
    if (strcmp(v->causality, "input") == 0) return NULL;
    if (strcmp(v->causality, "parameter") == 0) {
        if (in->state == STEP_COMPLETE && strcmp(v->variability, "tunable") != 0) {
            snprintf(why, size, "value reference %u (%s) is a fixed parameter: it can be set only before "
                     "fmi2ExitInitializationMode", vr, v->name);
            return why;
        }
        return NULL;
    }
    input_range(m, inputs, sizeof inputs);
    snprintf(why, size, "value reference %u (%s) is %s %s: only inputs and parameters can be set (%s)", vr, v->name,
             strchr("aeiou", v->causality[0]) ? "an" : "a", v->causality, inputs);
    return why;
}

/* checks every value reference of a get or set call; logs the first unfit one and returns 0 if any */
static int check_refs(instance *in, const char *call, int type, int set, const fmi2ValueReference vr[], size_t nvr,
                      const void *values) {
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        say(in, fmi2Error, "%s: %zu values, but no array of value references or values; refused", call, nvr);
        return 0;
    }
    char why[512], first[512];
    size_t bad = 0;
    for (size_t i = 0; i < nvr; i++)
        if (unfit(in, vr[i], type, set, why, sizeof why) != NULL && bad++ == 0) snprintf(first, sizeof first, "%s", why);
    if (bad == 0) return 1;
    if (bad == 1) say(in, fmi2Error, "%s: %s; refused, nothing %s", call, first, set ? "set" : "read");
    else say(in, fmi2Error, "%s: %s; and %zu more of the %zu value references cannot be %s; refused, nothing %s",
             call, first, bad - 1, nvr, set ? "set" : "read", set ? "set" : "read");
    return 0;
}

#define GETTER(fn, ctype, code, empty)                                                                          \
    EXPORT fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, ctype value[]) {         \
        instance *in = begin(c, #fn, MASK_GET);                                                               \
        if (in == NULL) return fmi2Error;                                                                     \
        if (!check_refs(in, #fn, code, 0, vr, nvr, value)) {                                                  \
            for (size_t i = 0; value != NULL && i < nvr; i++) value[i] = empty;                               \
            return refuse(in);                                                                                \
        }                                                                                                     \
        return done(in, outcome(in, backend.fn(in->real, vr, nvr, value), 1));                              \
    }
GETTER(fmi2GetReal, fmi2Real, T_REAL, NAN)
GETTER(fmi2GetInteger, fmi2Integer, T_INTEGER, 0)
GETTER(fmi2GetBoolean, fmi2Boolean, T_BOOLEAN, fmi2False)
GETTER(fmi2GetString, fmi2String, T_STRING, NULL)

#define SETTER(fn, ctype, code)                                                                                 \
    EXPORT fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const ctype value[]) {   \
        instance *in = begin(c, #fn, MASK_SET);                                                               \
        if (in == NULL) return fmi2Error;                                                                     \
        if (!check_refs(in, #fn, code, 1, vr, nvr, value)) return refuse(in);                                 \
        return done(in, outcome(in, backend.fn(in->real, vr, nvr, value), 1));                               \
    }
SETTER(fmi2SetReal, fmi2Real, T_REAL)
SETTER(fmi2SetInteger, fmi2Integer, T_INTEGER)
SETTER(fmi2SetBoolean, fmi2Boolean, T_BOOLEAN)
SETTER(fmi2SetString, fmi2String, T_STRING)

/* ---- FMU states ------------------------------------------------------------------------------------------ */
static saved *find_state(instance *in, fmi2FMUstate state) {
    for (saved *st = in->states; st != NULL; st = st->next)
        if (st->handle == (uintptr_t)state) return st;
    return NULL;
}

/* the saved state that *state names (NULL: a new one, added to the instance) or NULL when it names none */
static saved *target_state(instance *in, const char *call, fmi2FMUstate *state, int *created) {
    *created = 0;
    if (*state == NULL) {
        saved *st = calloc(1, sizeof *st);
        pthread_mutex_lock(&registry);
        st->handle = new_handle(STATE_TAG);
        pthread_mutex_unlock(&registry);
        *created = 1;
        return st;
    }
    saved *st = find_state(in, *state);
    if (st == NULL)
        say(in, fmi2Error, "%s: *FMUstate is neither NULL nor a state of this instance; refused", call);
    return st;
}

static void keep_state(instance *in, saved *st, int created, fmi2FMUstate *state) {
    if (created) {
        st->next = in->states;
        in->states = st;
    }
    *state = (fmi2FMUstate)st->handle;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    instance *in = begin(c, "fmi2GetFMUstate", MASK_STATE);
    if (in == NULL) return fmi2Error;
    if (state == NULL) {
        say(in, fmi2Error, "fmi2GetFMUstate: no place for the state (FMUstate is NULL); refused");
        return refuse(in);
    }
    int created;
    saved *st = target_state(in, "fmi2GetFMUstate", state, &created);
    if (st == NULL) return refuse(in);
    fmi2FMUstate real = NULL;
    fmi2Status s = outcome(in, backend.fmi2GetFMUstate(in->real, &real), 1);
    if (s <= fmi2Warning && real != NULL) {
        if (!created) backend.fmi2FreeFMUstate(in->real, &st->real); /* overwritten, as the standard says */
        st->real = real;
        keep_state(in, st, created, state);
    } else {
        if (created) free(st);
        if (s <= fmi2Warning) s = fmi2Error;
    }
    return done(in, s);
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    instance *in = begin(c, "fmi2SetFMUstate", MASK_STATE);
    if (in == NULL) return fmi2Error;
    saved *st = find_state(in, state);
    if (st == NULL) {
        say(in, fmi2Error, "fmi2SetFMUstate: not a state of this instance (freed, or from another one); refused, "
                           "nothing changed");
        return refuse(in);
    }
    fmi2Status s = outcome(in, backend.fmi2SetFMUstate(in->real, st->real), 1);
    if (s <= fmi2Warning) {
        fmi2Real t;
        if (in->state & (STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED | ERROR_STATE))
            in->state = STEP_COMPLETE; /* an instance restored after a failure can step again */
        if (backend.fmi2GetReal(in->real, &in->model->time_vr, 1, &t) <= fmi2Warning) in->time = t;
    }
    return done(in, s);
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    instance *in = begin(c, "fmi2FreeFMUstate", MASK_STATE);
    if (in == NULL) return fmi2Error;
    if (state == NULL || *state == NULL) return done(in, fmi2OK); /* nothing to free, as the standard says */
    saved **p = &in->states;
    while (*p != NULL && (*p)->handle != (uintptr_t)*state) p = &(*p)->next;
    if (*p == NULL) {
        say(in, fmi2Error, "fmi2FreeFMUstate: not a state of this instance (already freed, or from another one); "
                           "refused");
        return refuse(in);
    }
    saved *st = *p;
    *p = st->next;
    fmi2Status s = outcome(in, backend.fmi2FreeFMUstate(in->real, &st->real), 1);
    free(st);
    *state = NULL;
    return done(in, s);
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    instance *in = begin(c, "fmi2SerializedFMUstateSize", MASK_STATE);
    if (in == NULL) return fmi2Error;
    saved *st = find_state(in, state);
    if (st == NULL || size == NULL) {
        say(in, fmi2Error, "fmi2SerializedFMUstateSize: %s; refused",
            st == NULL ? "not a state of this instance" : "no place for the size");
        return refuse(in);
    }
    return done(in, outcome(in, backend.fmi2SerializedFMUstateSize(in->real, st->real, size), 1));
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    instance *in = begin(c, "fmi2SerializeFMUstate", MASK_STATE);
    if (in == NULL) return fmi2Error;
    saved *st = find_state(in, state);
    size_t needed = 0;
    if (st == NULL || bytes == NULL) {
        say(in, fmi2Error, "fmi2SerializeFMUstate: %s; refused",
            st == NULL ? "not a state of this instance" : "no buffer for the bytes");
        return refuse(in);
    }
    fmi2Status s = outcome(in, backend.fmi2SerializedFMUstateSize(in->real, st->real, &needed), 1);
    if (s > fmi2Warning) return done(in, s);
    if (needed > size) {
        say(in, fmi2Error, "fmi2SerializeFMUstate: the state needs %zu bytes, the buffer has %zu; refused", needed,
            size);
        return refuse(in);
    }
    /* exactly the state's size: pythonfmu copies as many bytes as it is told, past the end of its own */
    return done(in, outcome(in, backend.fmi2SerializeFMUstate(in->real, st->real, bytes, needed), 1));
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *state) {
    instance *in = begin(c, "fmi2DeSerializeFMUstate", MASK_STATE);
    if (in == NULL) return fmi2Error;
    if (state == NULL || (serializedState == NULL && size > 0)) {
        say(in, fmi2Error, "fmi2DeSerializeFMUstate: no %s; refused", state == NULL ? "place for the state" : "bytes");
        return refuse(in);
    }
    int created;
    saved *st = target_state(in, "fmi2DeSerializeFMUstate", state, &created);
    if (st == NULL) return refuse(in);
    fmi2FMUstate real = NULL;
    fmi2Status s = outcome(in, backend.fmi2DeSerializeFMUstate(in->real, serializedState, size, &real), 1);
    if (s <= fmi2Warning && real != NULL) {
        if (!created) backend.fmi2FreeFMUstate(in->real, &st->real);
        st->real = real;
        keep_state(in, st, created, state);
    } else {
        if (created) free(st);
        if (s <= fmi2Warning) s = fmi2Error;
    }
    return done(in, s);
}

/* ---- stepping -------------------------------------------------------------------------------------------- */
/* x as the shortest of %.15g, %.16g, %.17g that reads back as x */
static const char *num(double x, char *out, size_t size) {
    for (int digits = 15; digits <= 17; digits++) {
        snprintf(out, size, "%.*g", digits, x);
        if (strtod(out, NULL) == x || !isfinite(x)) break;
    }
    return out;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    instance *in = begin(c, "fmi2DoStep", STEP_COMPLETE);
    if (in == NULL) return fmi2Error;
    double t = currentCommunicationPoint, h = communicationStepSize, bound = in->model->max_step;
    char a[32], b[32], d[32];
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        say(in, fmi2Error, "fmi2DoStep at t = %s s with step size %s s: the step size must be positive and finite, "
            "and the time finite; refused, nothing changed", num(t, a, sizeof a), num(h, b, sizeof b));
        return refuse(in);
    }
    if (h > bound) {
        say(in, fmi2Error, "fmi2DoStep at t = %s s: step size %s s is longer than this FMU's bound on one step, "
            "%s s (the case's end time, case.end_time: one call may advance the solid at most as far as the whole "
            "case; build the FMU with a longer case.end_time for longer steps); refused, nothing changed",
            num(t, a, sizeof a), num(h, b, sizeof b), num(bound, d, sizeof d));
        return refuse(in);
    }
    double ulp = nextafter(fabs(in->time), INFINITY) - fabs(in->time);
    if (fabs(t - in->time) > 1e-9 * h + 4.0 * ulp) {
        say(in, fmi2Error, "fmi2DoStep from t = %s s, but the instance is at t = %s s (the communication point "
            "must be the end of the previous step, or the time of a restored state); refused, nothing changed",
            num(t, a, sizeof a), num(in->time, b, sizeof b));
        return refuse(in);
    }
    fmi2Status s = outcome(in, backend.fmi2DoStep(in->real, t, h, noSetFMUStatePriorToCurrentPoint), 0);
    if (s <= fmi2Warning) in->time = t + h;
    else if (s == fmi2Discard) in->state = STEP_FAILED; /* the solid failed, or refused its loads: its message */
    return done(in, s);
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {
    instance *in = begin(c, "fmi2CancelStep", STEP_IN_PROGRESS);
    if (in == NULL) return fmi2Error;
    return refuse(in); /* unreachable: no step is ever in progress between calls (doStep is synchronous) */
}

#define STATUS_GETTER(fn, ctype)                                                                                \
    EXPORT fmi2Status fn(fmi2Component c, const fmi2StatusKind kind, ctype *value) {                          \
        instance *in = begin(c, #fn, MASK_STATUS);                                                            \
        if (in == NULL) return fmi2Error;                                                                     \
        if (value == NULL) {                                                                                  \
            say(in, fmi2Error, "%s: no place for the value; refused", #fn);                                   \
            return refuse(in);                                                                                \
        }                                                                                                     \
        /* a query: its status (pythonfmu has no answer to some kinds) does not change the instance's state */ \
        fmi2Status s = backend.fn(in->real, kind, value);                                                     \
        return done(in, s == fmi2Pending ? fmi2Error : s);                                                    \
    }
STATUS_GETTER(fmi2GetStatus, fmi2Status)
STATUS_GETTER(fmi2GetRealStatus, fmi2Real)
STATUS_GETTER(fmi2GetIntegerStatus, fmi2Integer)
STATUS_GETTER(fmi2GetBooleanStatus, fmi2Boolean)
STATUS_GETTER(fmi2GetStringStatus, fmi2String)

/* ---- not provided by this FMU (its model description says so) --------------------------------------------- */
static fmi2Status unsupported(fmi2Component c, const char *call, int mask, const char *flag) {
    instance *in = begin(c, call, mask);
    if (in == NULL) return fmi2Error;
    say(in, fmi2Error, "%s: not provided by this FMU (%s); refused", call, flag);
    return refuse(in);
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                               size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                               size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative", MASK_GET, "providesDirectionalDerivative is false");
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives", MASK_SET, "canInterpolateInputs is false");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED |
                       ERROR_STATE, "maxOutputDerivativeOrder is 0");
}
