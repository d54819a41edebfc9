/*
 * The native layer of the quadfdi FMUs (Linux): what a host loads as
 * binaries/linux64/<modelIdentifier>.so.
 *
 * pythonfmu 0.7's own binary (shipped beside this one as libpythonfmu-export.so) runs the FMU's
 * Python code, but it does not link libpython: it expects the host process to provide the
 * Python C API. A Python host does (fmpy, libcosimpy, ecospy); any other host fails to load it
 * ("undefined symbol: _Py_NoneStruct"). This layer provides it and then forwards every fmi2*
 * call to pythonfmu's layer (but for the inputs, outputs and steps of an FMU that is stepping,
 * which take the direct lane described below):
 *
 *   1. If the process already has a Python (Py_IsInitialized is a global symbol), use it: a
 *      Python host changes nothing, same process, same interpreter, same results.
 *   2. Otherwise load libpython with RTLD_GLOBAL: $QUADFDI_LIBPYTHON if set, else the one
 *      recorded by `quadfdi build` in resources/quadfdi_python.txt, else a search of the usual
 *      places (the dynamic linker's path, pyenv, /usr/local/lib, /usr/lib*).
 *   3. If that Python is not initialized, initialize it: home from $QUADFDI_PYTHONHOME, the
 *      record, or the library's own prefix (checked for a standard library first, since
 *      Python aborts the process without one), no signal handlers; then release the GIL.
 *   4. dlopen pythonfmu's layer (its Py* references now resolve) and forward to it.
 *
 * Forwarding also lets the FMU return the status FMI 2.0 asks for: pythonfmu 0.7 returns
 * fmi2Fatal for any Python exception and fmi2Discard when do_step refuses a step. The FMU's
 * Python code logs the project's own errors (a bad parameter, input, step size or state) with
 * status fmi2Error before failing; a call whose first message of status fmi2Error or worse has
 * status fmi2Error returns fmi2Error. To see those messages whatever the host asked for, this
 * layer keeps pythonfmu's logging on and applies the host's loggingOn and categories itself.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <glob.h>
#include <limits.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

#define EXPORT __attribute__((visibility("default")))
#define INNER_LIBRARY "libpythonfmu-export.so"
#define PYTHON_RECORD "quadfdi_python.txt"

/* --- the FMI 2.0 types (the ABI of fmi2TypesPlatform.h and fmi2FunctionTypes.h) ----------- */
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

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum {
    fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated
} fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* --- pythonfmu's layer ---------------------------------------------------------------------- */
typedef fmi2Component (*InstantiateFn)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*FreeInstanceFn)(fmi2Component);
typedef fmi2Status (*SetDebugLoggingFn)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
typedef fmi2Status (*SetupExperimentFn)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                        fmi2Boolean, fmi2Real);
typedef fmi2Status (*PlainFn)(fmi2Component);
typedef fmi2Status (*GetRealFn)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*GetIntegerFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                   fmi2Integer[]);
typedef fmi2Status (*GetBooleanFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                   fmi2Boolean[]);
typedef fmi2Status (*GetStringFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                  fmi2String[]);
typedef fmi2Status (*SetRealFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                const fmi2Real[]);
typedef fmi2Status (*SetIntegerFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                   const fmi2Integer[]);
typedef fmi2Status (*SetBooleanFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                   const fmi2Boolean[]);
typedef fmi2Status (*SetStringFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                  const fmi2String[]);
typedef fmi2Status (*GetStateFn)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*SetStateFn)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*StateSizeFn)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*SerializeFn)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
typedef fmi2Status (*DeserializeFn)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
typedef fmi2Status (*DirectionalFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                    const fmi2ValueReference[], size_t, const fmi2Real[],
                                    fmi2Real[]);
typedef fmi2Status (*SetInputDerivativesFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                            const fmi2Integer[], const fmi2Real[]);
typedef fmi2Status (*GetOutputDerivativesFn)(fmi2Component, const fmi2ValueReference[], size_t,
                                             const fmi2Integer[], fmi2Real[]);
typedef fmi2Status (*DoStepFn)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*StatusFn)(fmi2Component, const fmi2StatusKind, fmi2Status *);
typedef fmi2Status (*RealStatusFn)(fmi2Component, const fmi2StatusKind, fmi2Real *);
typedef fmi2Status (*IntegerStatusFn)(fmi2Component, const fmi2StatusKind, fmi2Integer *);
typedef fmi2Status (*BooleanStatusFn)(fmi2Component, const fmi2StatusKind, fmi2Boolean *);
typedef fmi2Status (*StringStatusFn)(fmi2Component, const fmi2StatusKind, fmi2String *);

static struct {
    InstantiateFn Instantiate;
    FreeInstanceFn FreeInstance;
    SetupExperimentFn SetupExperiment;
    PlainFn EnterInitializationMode, ExitInitializationMode, Terminate, Reset, CancelStep;
    GetRealFn GetReal;
    GetIntegerFn GetInteger;
    GetBooleanFn GetBoolean;
    GetStringFn GetString;
    SetRealFn SetReal;
    SetIntegerFn SetInteger;
    SetBooleanFn SetBoolean;
    SetStringFn SetString;
    GetStateFn GetFMUstate;
    SetStateFn SetFMUstate;
    GetStateFn FreeFMUstate;
    StateSizeFn SerializedFMUstateSize;
    SerializeFn SerializeFMUstate;
    DeserializeFn DeSerializeFMUstate;
    DirectionalFn GetDirectionalDerivative;
    SetInputDerivativesFn SetRealInputDerivatives;
    GetOutputDerivativesFn GetRealOutputDerivatives;
    DoStepFn DoStep;
    StatusFn GetStatus;
    RealStatusFn GetRealStatus;
    IntegerStatusFn GetIntegerStatus;
    BooleanStatusFn GetBooleanStatus;
    StringStatusFn GetStringStatus;
} F;

static pthread_mutex_t g_lock = PTHREAD_MUTEX_INITIALIZER;
static int g_ready;              /* Python there and pythonfmu's layer loaded */
static char g_failure[4096];     /* why not, once it failed (it is not tried again) */

/* The direct lane (see "the direct lane" below): what one instance shares with its slave. */
enum { REAL_IN, INT_IN, REAL_OUT, INT_OUT, N_KINDS };
typedef struct {
    void *slave;              /* the FMU's Python slave object (a reference of ours), or NULL */
    void *step, *sync, *pull; /* its bound methods _lane_step, _lane_sync, _lane_pull, when open */
    int open;                 /* stepping, with the arrays below */
    int dirty;                /* inputs written here that the slave has not read yet */
    int fresh;                /* the output arrays hold the slave's outputs as they are now */
    size_t n_map;             /* value references 0 .. n_map - 1 are mapped */
    int *slot[N_KINDS];       /* per kind: value reference -> index into its array, or -1 */
    double *real_in, *real_out;
    int *int_in, *int_out;
} Lane;

/* One instance: pythonfmu's, with the host's callbacks and the messages' first bad status. */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions relay;    /* what pythonfmu gets: its logger is relay_log */
    int logging;                    /* the host's loggingOn */
    size_t n_categories;
    char **categories;              /* the host's categories (none: all) */
    int first_bad;                  /* status of the call's first message >= fmi2Error, or -1 */
    Lane lane;
} Instance;

/* --- small helpers -------------------------------------------------------------------------- */
static void append(char *buf, size_t size, const char *fmt, const char *a, const char *b)
{
    size_t used = strlen(buf);
    if (used < size) snprintf(buf + used, size - used, fmt, a, b);
}

static int is_file(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

/* The directory of this library, from where the host loaded it. */
static int own_directory(char *out, size_t size)
{
    Dl_info info;
    char real[PATH_MAX];
    if (!dladdr((void *)&own_directory, &info) || !info.dli_fname) return -1;
    if (!realpath(info.dli_fname, real)) return -1;
    char *slash = strrchr(real, '/');
    if (!slash) return -1;
    *slash = '\0';
    snprintf(out, size, "%s", real);
    return 0;
}

/* The local path of a file: URI (file:///p, file://localhost/p, file:/p), %XX decoded. */
static int uri_to_path(const char *uri, char *out, size_t size)
{
    const char *p;
    if (!uri || strncmp(uri, "file:", 5) != 0) return -1;
    p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//", 2) == 0) return -1;  /* another host */
    size_t n = 0;
    for (; *p && n + 1 < size; ++p) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end == '\0') {
                out[n++] = (char)v;
                p += 2;
                continue;
            }
        }
        out[n++] = *p;
    }
    out[n] = '\0';
    while (n > 1 && out[n - 1] == '/') out[--n] = '\0';
    return out[0] == '/' ? 0 : -1;
}

/* --- finding and starting Python ------------------------------------------------------------ */
typedef int (*IsInitializedFn)(void);

/* resources/quadfdi_python.txt: "libpython=..." and "home=..." lines written by the build. */
static void read_record(const char *resources, char *lib, char *home, size_t size)
{
    char path[PATH_MAX], line[PATH_MAX + 32];
    lib[0] = home[0] = '\0';
    snprintf(path, sizeof path, "%s/%s", resources, PYTHON_RECORD);
    FILE *f = fopen(path, "r");
    if (!f) return;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = '\0';
        if (strncmp(line, "libpython=", 10) == 0) snprintf(lib, size, "%s", line + 10);
        else if (strncmp(line, "home=", 5) == 0) snprintf(home, size, "%s", line + 5);
    }
    fclose(f);
}

static void *try_load(const char *name, char *tried, size_t size)
{
    void *h = dlopen(name, RTLD_NOW | RTLD_GLOBAL);
    if (!h) append(tried, size, "%s%s; ", name, "");
    return h;
}

/* The usual places, newest Python first: the dynamic linker's own path, then directories. */
static void *search_libpython(char *tried, size_t size)
{
    static const char *dirs[] = {"/usr/local/lib", "/usr/lib/x86_64-linux-gnu", "/usr/lib64",
                                 "/usr/lib", "/opt/conda/lib", NULL};
    char name[PATH_MAX];
    void *h;
    for (int minor = 20; minor >= 8; --minor) {
        snprintf(name, sizeof name, "libpython3.%d.so.1.0", minor);
        if ((h = dlopen(name, RTLD_NOW | RTLD_GLOBAL))) return h;
        for (const char **d = dirs; *d; ++d) {
            snprintf(name, sizeof name, "%s/libpython3.%d.so.1.0", *d, minor);
            if (is_file(name) && (h = dlopen(name, RTLD_NOW | RTLD_GLOBAL))) return h;
        }
    }
    const char *user = getenv("HOME");
    if (user && *user) {
        glob_t g;
        snprintf(name, sizeof name, "%s/.pyenv/versions/3.*/lib/libpython3.*.so.1.0", user);
        if (glob(name, 0, NULL, &g) == 0) {
            for (size_t i = g.gl_pathc; i-- > 0;) {  /* sorted: the last is the newest */
                if ((h = dlopen(g.gl_pathv[i], RTLD_NOW | RTLD_GLOBAL))) {
                    globfree(&g);
                    return h;
                }
            }
            globfree(&g);
        }
    }
    append(tried, size, "%s%s", "libpython3.20 .. 3.8 on the dynamic linker's path, in "
           "/usr/local/lib, /usr/lib/x86_64-linux-gnu, /usr/lib64, /usr/lib, /opt/conda/lib",
           user && *user ? " and ~/.pyenv/versions" : "");
    return NULL;
}

/* "3.11" from Py_GetVersion ("3.11.7 (main, ...)"), callable before initialization. */
static int python_version(char *out, size_t size)
{
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT,
                                                                    "Py_GetVersion");
    int major, minor;
    if (!get_version || sscanf(get_version(), "%d.%d", &major, &minor) != 2) return -1;
    snprintf(out, size, "%d.%d", major, minor);
    return 0;
}

static int has_stdlib(const char *home, const char *version)
{
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/lib/python%s/encodings/__init__.py", home, version);
    return is_file(path);
}

/* The prefix of the libpython that defines Py_IsInitialized: <prefix>/lib/libpython3.X.so or
   <prefix>/lib/<multiarch>/libpython3.X.so, whichever holds the standard library. */
static int derive_home(void *symbol, const char *version, char *out, size_t size)
{
    Dl_info info;
    char real[PATH_MAX];
    if (!dladdr(symbol, &info) || !info.dli_fname || !realpath(info.dli_fname, real)) return -1;
    for (int up = 0; up < 3; ++up) {
        char *slash = strrchr(real, '/');
        if (!slash || slash == real) return -1;
        *slash = '\0';
        if (up > 0 && has_stdlib(real, version)) {
            snprintf(out, size, "%s", real);
            return 0;
        }
    }
    return -1;
}

static int start_python(IsInitializedFn is_initialized, const char *home, char *why,
                        size_t size)
{
    char version[16], derived[PATH_MAX];
    if (python_version(version, sizeof version) != 0) {
        snprintf(why, size, "the loaded libpython has no Py_GetVersion: not a Python 3");
        return -1;
    }
    const char *override = getenv("QUADFDI_PYTHONHOME");
    if (override && *override) home = override;
    if (!home || !*home) {
        if (derive_home((void *)is_initialized, version, derived, sizeof derived) != 0) {
            snprintf(why, size, "found libpython %s but not its standard library next to it: "
                     "set QUADFDI_PYTHONHOME to its prefix (where lib/python%s is)", version,
                     version);
            return -1;
        }
        home = derived;
    }
    if (!has_stdlib(home, version)) {
        snprintf(why, size, "no standard library of Python %s in %s/lib/python%s (from %s)",
                 version, home, version, override && *override ? "QUADFDI_PYTHONHOME"
                 : "the build's record or the library's location");
        return -1;
    }
    void (*set_home)(const wchar_t *) = (void (*)(const wchar_t *))dlsym(RTLD_DEFAULT,
                                                                         "Py_SetPythonHome");
    wchar_t *(*decode)(const char *, size_t *) =
        (wchar_t *(*)(const char *, size_t *))dlsym(RTLD_DEFAULT, "Py_DecodeLocale");
    void (*initialize)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "Py_InitializeEx");
    void *(*save_thread)(void) = (void *(*)(void))dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
    if (!initialize || !save_thread) {
        snprintf(why, size, "the loaded libpython %s lacks Py_InitializeEx or "
                 "PyEval_SaveThread", version);
        return -1;
    }
    if (set_home && decode) {
        /* Python keeps the pointer: it must live as long as the process */
        static wchar_t *home_w;
        home_w = decode(home, NULL);
        if (home_w) set_home(home_w);
    }
    initialize(0);  /* 0: leave the host's signal handlers alone */
    if (!is_initialized()) {
        snprintf(why, size, "Python %s (home %s) did not initialize", version, home);
        return -1;
    }
    save_thread();  /* release the GIL: pythonfmu takes it per call, from any thread */
    return 0;
}

static int ensure_python(const char *resources, char *why, size_t size)
{
    IsInitializedFn is_initialized = (IsInitializedFn)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    char lib[PATH_MAX], home[PATH_MAX], tried[2048] = "";
    const char *use_home = NULL;
    if (!is_initialized) {
        void *h = NULL;
        const char *env = getenv("QUADFDI_LIBPYTHON");
        if (env && *env) {
            if (!(h = dlopen(env, RTLD_NOW | RTLD_GLOBAL))) {
                snprintf(why, size, "QUADFDI_LIBPYTHON=%s cannot be loaded: %s", env,
                         dlerror());
                return -1;
            }
        } else {
            read_record(resources, lib, home, sizeof lib);
            if (lib[0] && (h = try_load(lib, tried, sizeof tried)) && home[0]) use_home = home;
            if (!h) h = search_libpython(tried, sizeof tried);
        }
        if (!h) {
            snprintf(why, size, "no Python 3 shared library found (tried %s): install Python 3 "
                     "with libpython3.X.so, or set QUADFDI_LIBPYTHON to its path", tried);
            return -1;
        }
        is_initialized = (IsInitializedFn)dlsym(h, "Py_IsInitialized");
        if (!is_initialized) {
            snprintf(why, size, "%s is not a Python library (no Py_IsInitialized)",
                     env && *env ? env : "the library found");
            return -1;
        }
    }
    if (is_initialized()) return 0;  /* the host's own interpreter */
    return start_python(is_initialized, use_home, why, size);
}

#define BIND(name)                                                                     \
    do {                                                                               \
        *(void **)(&F.name) = dlsym(inner, "fmi2" #name);                              \
        if (!F.name) {                                                                 \
            snprintf(why, size, "%s has no fmi2" #name, path);                         \
            return -1;                                                                 \
        }                                                                              \
    } while (0)

/* pythonfmu 0.7 keeps its interpreter state in a static std::shared_ptr<PyState>. At process exit
   (or when its library is unloaded) the shared_ptr's destructor runs first (registered with
   __cxa_atexit when the library was loaded) and then the library's destructor
   (onLibraryUnload -> finalizePythonInterpreter) resets that already destroyed shared_ptr again:
   it decrements the use count inside the freed control block. That write into freed memory now
   and then corrupts the heap, and the process aborts at exit with glibc's "corrupted
   double-linked list" (one cosim run in 40-60 here; valgrind shows the invalid access in every
   run; NTNU-IHB/PythonFMU#228 reports the same abort). Resetting the shared_ptr once ourselves,
   from an atexit handler registered after pythonfmu's own (so run before it, at exit or when
   this layer is unloaded), leaves both of pythonfmu's calls an empty shared_ptr. The reset only
   joins PyState's worker thread, which has already returned: the Python it would finalize is
   the host's or ours, never its own. */
static void (*g_inner_finalize)(void);

static void reset_inner_state(void)
{
    if (g_inner_finalize) g_inner_finalize();
}

static int load_inner(char *why, size_t size)
{
    char dir[PATH_MAX], path[PATH_MAX + 64];
    if (own_directory(dir, sizeof dir) != 0) {
        snprintf(why, size, "cannot tell where this FMU's binary is");
        return -1;
    }
    snprintf(path, sizeof path, "%s/%s", dir, INNER_LIBRARY);
    void *inner = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!inner) {
        snprintf(why, size, "cannot load pythonfmu's layer %s: %s", path, dlerror());
        return -1;
    }
    BIND(Instantiate); BIND(FreeInstance); BIND(SetupExperiment);
    BIND(EnterInitializationMode); BIND(ExitInitializationMode); BIND(Terminate);
    BIND(Reset); BIND(CancelStep); BIND(GetReal); BIND(GetInteger); BIND(GetBoolean);
    BIND(GetString); BIND(SetReal); BIND(SetInteger); BIND(SetBoolean); BIND(SetString);
    BIND(GetFMUstate); BIND(SetFMUstate); BIND(FreeFMUstate); BIND(SerializedFMUstateSize);
    BIND(SerializeFMUstate); BIND(DeSerializeFMUstate); BIND(GetDirectionalDerivative);
    BIND(SetRealInputDerivatives); BIND(GetRealOutputDerivatives); BIND(DoStep);
    BIND(GetStatus); BIND(GetRealStatus); BIND(GetIntegerStatus); BIND(GetBooleanStatus);
    BIND(GetStringStatus);
    *(void **)(&g_inner_finalize) = dlsym(inner, "finalizePythonInterpreter");
    if (g_inner_finalize) atexit(reset_inner_state);
    return 0;
}

/* --- messages and statuses ------------------------------------------------------------------ */
static int wanted(const Instance *c, fmi2String category)
{
    if (!c->logging || !c->host.logger) return 0;
    if (c->n_categories == 0) return 1;
    for (size_t i = 0; i < c->n_categories; ++i)
        if (category && strcmp(category, c->categories[i]) == 0) return 1;
    return 0;
}

/* The host's logger takes a printf format: a message is passed with its '%' doubled. */
static void to_host(const fmi2CallbackFunctions *host, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message)
{
    if (!host || !host->logger) return;
    if (!message) message = "";
    if (!strchr(message, '%')) {
        host->logger(host->componentEnvironment, name, status, category, message);
        return;
    }
    size_t n = strlen(message);
    char *escaped = malloc(2 * n + 1);
    if (!escaped) return;
    char *q = escaped;
    for (const char *p = message; *p; ++p) {
        *q++ = *p;
        if (*p == '%') *q++ = '%';
    }
    *q = '\0';
    host->logger(host->componentEnvironment, name, status, category, escaped);
    free(escaped);
}

static void relay_log(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                      fmi2String category, fmi2String message, ...)
{
    Instance *c = (Instance *)env;
    if (status >= fmi2Error && c->first_bad < 0) c->first_bad = (int)status;
    if (wanted(c, category)) to_host(&c->host, name, status, category, message);
}

/* A failure the FMU's code reported as the project's own error is fmi2Error, whatever
   pythonfmu made of it (fmi2Fatal for the exception, fmi2Discard for a refused step, fmi2OK
   for an ignored value). */
static fmi2Status settle(const Instance *c, fmi2Status status)
{
    return c->first_bad == fmi2Error ? fmi2Error : status;
}

#define CALL(expr)                                                                     \
    do {                                                                               \
        if (!c) return fmi2Error;                                                      \
        c->first_bad = -1;                                                             \
        return settle(c, (expr));                                                      \
    } while (0)

/* --- the direct lane ------------------------------------------------------------------------
 *
 * pythonfmu's layer costs 2-4 us a call (it builds a Python list of the value references, calls
 * the slave's method through a format string and drains the log queue), 8-40 us of each FMU
 * step at 1 ms. While the FMU steps, this layer keeps the slave's inputs and outputs in four
 * arrays that the slave shares with it (ComponentSlave._lane_open: doubles and C ints, one slot
 * per input or output): fmi2SetReal/SetInteger of inputs and fmi2GetReal/GetInteger of outputs
 * are then copies here, with no Python at all, and fmi2DoStep is one call of the slave's
 * _lane_step (inputs read from their arrays if written, Instance.do_step, outputs written).
 * Every other call, and every call the lane does not cover (a parameter, an input read, a
 * Boolean, a list that mixes kinds), goes to pythonfmu's layer as before, after the slave has
 * read the inputs written here (_lane_sync) and followed, if the call may have changed them, by
 * _lane_pull (the arrays from the slave; false once the slave is no longer stepping, which
 * closes the lane). A step the slave refuses (a bad input or step size) returns 1 without
 * advancing and is made again through pythonfmu's layer, which logs why and gives its status.
 * The values are the same doubles either way: results do not change. The lane opens after
 * fmi2ExitInitializationMode and closes at fmi2Terminate, fmi2Reset and fmi2FreeInstance;
 * $QUADFDI_FMU_LANE=0 switches it off (for a measurement, or a host that wants pythonfmu's
 * layer alone). */
static struct {
    int (*GILState_Ensure)(void);
    void (*GILState_Release)(int);
    void *(*Sys_GetObject)(const char *);
    int (*Sys_SetObject)(const char *, void *);
    void (*IncRef)(void *);
    void (*DecRef)(void *);
    void *(*Object_GetAttrString)(void *, const char *);
    void *(*Object_CallObject)(void *, void *);
    void *(*Object_CallFunction)(void *, const char *, ...);
    int (*Object_IsTrue)(void *);
    long (*Long_AsLong)(void *);
    void *(*Long_AsVoidPtr)(void *);
    long (*Tuple_Size)(void *);
    void *(*Tuple_GetItem)(void *, long);
    void (*Err_Clear)(void);
    void *(*Err_Occurred)(void);
} P;
static int g_lane;  /* 1: the Python C API above is bound and the lane is not switched off */
#define SLAVE_SLOT "_quadfdi_fmu_slave"  /* sys attribute a new ComponentSlave sets to itself */

#define PY(field, symbol)                                                              \
    if (!(*(void **)(&P.field) = dlsym(RTLD_DEFAULT, symbol))) return 0
static int bind_lane(void)
{
    const char *off = getenv("QUADFDI_FMU_LANE");
    if (off && strcmp(off, "0") == 0) return 0;
    PY(GILState_Ensure, "PyGILState_Ensure"); PY(GILState_Release, "PyGILState_Release");
    PY(Sys_GetObject, "PySys_GetObject"); PY(Sys_SetObject, "PySys_SetObject");
    PY(IncRef, "Py_IncRef"); PY(DecRef, "Py_DecRef");
    PY(Object_GetAttrString, "PyObject_GetAttrString");
    PY(Object_CallObject, "PyObject_CallObject");
    PY(Object_CallFunction, "PyObject_CallFunction"); PY(Object_IsTrue, "PyObject_IsTrue");
    PY(Long_AsLong, "PyLong_AsLong"); PY(Long_AsVoidPtr, "PyLong_AsVoidPtr");
    PY(Tuple_Size, "PyTuple_Size"); PY(Tuple_GetItem, "PyTuple_GetItem");
    PY(Err_Clear, "PyErr_Clear"); PY(Err_Occurred, "PyErr_Occurred");
    return 1;
}
#undef PY

static void drop(void **obj)  /* GIL held */
{
    if (*obj) P.DecRef(*obj);
    *obj = NULL;
}

/* Close the lane (GIL held): the slave keeps the values, this layer forgets the arrays. */
static void lane_close(Lane *l)
{
    l->open = l->dirty = l->fresh = 0;
    drop(&l->step); drop(&l->sync); drop(&l->pull);
    for (int k = 0; k < N_KINDS; ++k) {
        free(l->slot[k]);
        l->slot[k] = NULL;
    }
    l->n_map = 0;
    l->real_in = l->real_out = NULL;
    l->int_in = l->int_out = NULL;
}

/* Before pythonfmu's instantiate or reset runs the slave's constructor (GIL held). */
static void lane_expect_slave(void)
{
    if (!g_lane) return;
    if (P.Sys_SetObject(SLAVE_SLOT, NULL) != 0) P.Err_Clear();
    if (P.Err_Occurred()) P.Err_Clear();
}

/* After it (GIL held): the slave the constructor left, if it is ours. */
static void lane_take_slave(Lane *l)
{
    if (!g_lane) return;
    lane_close(l);
    drop(&l->slave);
    void *s = P.Sys_GetObject(SLAVE_SLOT);  /* borrowed */
    if (!s) {
        if (P.Err_Occurred()) P.Err_Clear();
        return;
    }
    P.IncRef(s);
    l->slave = s;
    if (P.Sys_SetObject(SLAVE_SLOT, NULL) != 0) P.Err_Clear();
}

/* The arrays of one kind from _lane_open's tuple: (address, value references). */
static int lane_kind(Lane *l, void *tuple, int kind, void **array)
{
    void *addr = P.Tuple_GetItem(tuple, 1 + 2 * kind);
    void *vrs = P.Tuple_GetItem(tuple, 2 + 2 * kind);
    if (!addr || !vrs) return -1;
    *array = P.Long_AsVoidPtr(addr);
    long n = P.Tuple_Size(vrs);
    if (n < 0 || P.Err_Occurred()) return -1;
    if (n > 0 && !*array) return -1;
    l->slot[kind] = malloc((l->n_map ? l->n_map : 1) * sizeof(int));
    if (!l->slot[kind]) return -1;
    for (size_t i = 0; i < l->n_map; ++i) l->slot[kind][i] = -1;
    for (long i = 0; i < n; ++i) {
        long vr = P.Long_AsLong(P.Tuple_GetItem(vrs, i));
        if (vr < 0 || (size_t)vr >= l->n_map) return -1;
        l->slot[kind][vr] = (int)i;
    }
    return 0;
}

/* Open the lane once the slave steps (after fmi2ExitInitializationMode). */
static void lane_open(Lane *l)
{
    if (!g_lane || !l->slave) return;
    int gil = P.GILState_Ensure();
    lane_close(l);
    void *fn = P.Object_GetAttrString(l->slave, "_lane_open");
    void *t = fn ? P.Object_CallObject(fn, NULL) : NULL;
    if (fn) P.DecRef(fn);
    int ok = t && P.Tuple_Size(t) == 9;
    if (ok) {
        l->n_map = (size_t)P.Long_AsLong(P.Tuple_GetItem(t, 0));
        ok = !P.Err_Occurred()
             && lane_kind(l, t, REAL_IN, (void **)&l->real_in) == 0
             && lane_kind(l, t, INT_IN, (void **)&l->int_in) == 0
             && lane_kind(l, t, REAL_OUT, (void **)&l->real_out) == 0
             && lane_kind(l, t, INT_OUT, (void **)&l->int_out) == 0
             && (l->step = P.Object_GetAttrString(l->slave, "_lane_step"))
             && (l->sync = P.Object_GetAttrString(l->slave, "_lane_sync"))
             && (l->pull = P.Object_GetAttrString(l->slave, "_lane_pull"));
    }
    if (t) P.DecRef(t);
    if (ok) l->open = 1;
    else lane_close(l);
    if (P.Err_Occurred()) P.Err_Clear();
    P.GILState_Release(gil);
}

/* Call a no-argument method of the slave; its truth, 0 on an exception. */
static int lane_call(void *method)
{
    int gil = P.GILState_Ensure();
    void *r = P.Object_CallObject(method, NULL);
    int truth = r ? P.Object_IsTrue(r) == 1 : 0;
    if (r) P.DecRef(r);
    if (P.Err_Occurred()) P.Err_Clear();
    P.GILState_Release(gil);
    return truth;
}

/* lane_close from outside Python: takes the GIL for it. */
static void lane_shut(Lane *l)
{
    int gil = P.GILState_Ensure();
    lane_close(l);
    P.GILState_Release(gil);
}

/* Before a call to pythonfmu's layer: the slave reads the inputs written here. */
static void lane_flush(Lane *l)
{
    if (l->open && l->dirty) {
        l->dirty = 0;
        if (!lane_call(l->sync)) lane_shut(l);
    }
}

/* After a call to pythonfmu's layer that may have changed inputs, outputs or the phase. */
static void lane_after(Lane *l)
{
    if (!l->open) return;
    l->fresh = 0;
    if (!lane_call(l->pull)) lane_shut(l);
}

/* One step through the lane: 0 done, else the caller goes through pythonfmu's layer (see
   ComponentSlave._lane_step: 0 done, 2 done with the outputs left to pythonfmu's layer, 1
   refused, 3 failed part-way, which pythonfmu's fmi2DoStep then reports). */
static int lane_step(Lane *l, double t, double dt)
{
    int gil = P.GILState_Ensure();
    void *r = P.Object_CallFunction(l->step, "ddi", t, dt, l->dirty);
    long rc = 1;
    if (r) {
        rc = P.Long_AsLong(r);
        P.DecRef(r);
    }
    if (P.Err_Occurred()) {
        P.Err_Clear();
        rc = 1;
    }
    P.GILState_Release(gil);
    l->dirty = 0;
    l->fresh = rc == 0;
    return rc == 0 || rc == 2 ? 0 : 1;
}

/* Are all of vr[] of this kind (and the outputs current, for an output kind)? */
static int lane_covers(const Lane *l, int kind, const fmi2ValueReference vr[], size_t nvr)
{
    if (!l->open || (kind >= REAL_OUT && !l->fresh)) return 0;
    const int *slot = l->slot[kind];
    for (size_t i = 0; i < nvr; ++i)
        if (vr[i] >= l->n_map || slot[vr[i]] < 0) return 0;
    return 1;
}

/* A call to pythonfmu's layer: flush first; after a call that may change the instance, pull. */
#define FORWARD(changes, expr)                                                         \
    do {                                                                               \
        if (!c) return fmi2Error;                                                      \
        lane_flush(&c->lane);                                                          \
        c->first_bad = -1;                                                             \
        fmi2Status status_ = settle(c, (expr));                                        \
        if (changes) lane_after(&c->lane);                                             \
        return status_;                                                                \
    } while (0)

/* --- the FMI 2.0 functions ------------------------------------------------------------------ */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }

EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char resources[PATH_MAX], uri[PATH_MAX + 16], why[sizeof g_failure];
    if (uri_to_path(fmuResourceLocation, resources, sizeof resources) != 0) {
        char dir[PATH_MAX];  /* <fmu>/binaries/linux64/ -> <fmu>/resources */
        if (own_directory(dir, sizeof dir) != 0) dir[0] = '\0';
        snprintf(resources, sizeof resources, "%s/../../resources", dir);
    }
    pthread_mutex_lock(&g_lock);
    if (!g_ready && !g_failure[0]) {
        why[0] = '\0';
        if (ensure_python(resources, why, sizeof why) == 0 && load_inner(why, sizeof why) == 0) {
            g_ready = 1;
            g_lane = bind_lane();
        } else
            snprintf(g_failure, sizeof g_failure, "%s", why);
    }
    pthread_mutex_unlock(&g_lock);
    if (!g_ready) {
        char message[sizeof g_failure + 128];
        snprintf(message, sizeof message, "quadfdi FMU %s: %s (see the FMU documentation, "
                 "docs/fmus.md)", instanceName ? instanceName : "", g_failure);
        fprintf(stderr, "%s\n", message);
        to_host(functions, instanceName, fmi2Fatal, "logStatusFatal", message);
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    if (functions) c->host = *functions;
    c->relay = c->host;
    c->relay.logger = relay_log;
    c->relay.componentEnvironment = c;
    c->logging = loggingOn == fmi2True;
    c->first_bad = -1;
    snprintf(uri, sizeof uri, "file://%s", resources);
    /* the GIL held across pythonfmu's instantiate (it takes it again, which a thread may): no
       other thread's slave can take the sys attribute the new slave sets before we read it */
    int gil = g_lane ? P.GILState_Ensure() : 0;
    lane_expect_slave();
    c->inner = F.Instantiate(instanceName, fmuType, fmuGUID, uri, &c->relay, visible, fmi2True);
    if (c->inner) lane_take_slave(&c->lane);
    if (g_lane) P.GILState_Release(gil);
    if (!c->inner) {
        free(c);
        return NULL;
    }
    return c;
}

static void drop_categories(Instance *c)
{
    for (size_t i = 0; i < c->n_categories; ++i) free(c->categories[i]);
    free(c->categories);
    c->categories = NULL;
    c->n_categories = 0;
}

EXPORT void fmi2FreeInstance(fmi2Component component)
{
    Instance *c = (Instance *)component;
    if (!c) return;
    if (g_lane) {
        int gil = P.GILState_Ensure();
        lane_close(&c->lane);
        drop(&c->lane.slave);
        P.GILState_Release(gil);
    }
    F.FreeInstance(c->inner);
    drop_categories(c);
    free(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn,
                                      size_t nCategories, const fmi2String categories[])
{
    Instance *c = (Instance *)component;
    if (!c) return fmi2Error;
    drop_categories(c);
    c->logging = loggingOn == fmi2True;
    if (nCategories > 0 && categories) {
        c->categories = calloc(nCategories, sizeof *c->categories);
        if (!c->categories) return fmi2Error;
        for (size_t i = 0; i < nCategories; ++i)
            c->categories[i] = strdup(categories[i] ? categories[i] : "");
        c->n_categories = nCategories;
    }
    return fmi2OK;
}

#define C ((Instance *)component)
#define INNER (((Instance *)component)->inner)

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *c = C;
    FORWARD(1, F.SetupExperiment(INNER, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                 stopTime));
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    Instance *c = C;
    FORWARD(1, F.EnterInitializationMode(INNER));
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    Instance *c = C;
    if (!c) return fmi2Error;
    lane_flush(&c->lane);
    c->first_bad = -1;
    fmi2Status status = settle(c, F.ExitInitializationMode(INNER));
    if (status <= fmi2Warning) lane_open(&c->lane);
    return status;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component component)
{
    Instance *c = C;
    if (!c) return fmi2Error;
    lane_flush(&c->lane);
    if (c->lane.open) lane_shut(&c->lane);
    CALL(F.Terminate(INNER));
}

EXPORT fmi2Status fmi2Reset(fmi2Component component)
{
    Instance *c = C;
    if (!c) return fmi2Error;
    lane_flush(&c->lane);
    c->first_bad = -1;
    /* pythonfmu's reset builds a new slave: take it as at instantiation */
    int gil = g_lane ? P.GILState_Ensure() : 0;
    lane_expect_slave();
    fmi2Status status = settle(c, F.Reset(INNER));
    lane_take_slave(&c->lane);
    if (g_lane) P.GILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[],
                              size_t nvr, fmi2Real value[])
{
    Instance *c = C;
    if (c && lane_covers(&c->lane, REAL_OUT, vr, nvr)) {
        const int *slot = c->lane.slot[REAL_OUT];
        for (size_t i = 0; i < nvr; ++i) value[i] = c->lane.real_out[slot[vr[i]]];
        return fmi2OK;
    }
    FORWARD(0, F.GetReal(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, fmi2Integer value[])
{
    Instance *c = C;
    if (c && lane_covers(&c->lane, INT_OUT, vr, nvr)) {
        const int *slot = c->lane.slot[INT_OUT];
        for (size_t i = 0; i < nvr; ++i) value[i] = c->lane.int_out[slot[vr[i]]];
        return fmi2OK;
    }
    FORWARD(0, F.GetInteger(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, fmi2Boolean value[])
{
    Instance *c = C;
    FORWARD(0, F.GetBoolean(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[],
                                size_t nvr, fmi2String value[])
{
    Instance *c = C;
    FORWARD(0, F.GetString(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[],
                              size_t nvr, const fmi2Real value[])
{
    Instance *c = C;
    if (c && lane_covers(&c->lane, REAL_IN, vr, nvr)) {
        const int *slot = c->lane.slot[REAL_IN];
        for (size_t i = 0; i < nvr; ++i) c->lane.real_in[slot[vr[i]]] = value[i];
        if (nvr) c->lane.dirty = 1;
        return fmi2OK;
    }
    FORWARD(1, F.SetReal(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, const fmi2Integer value[])
{
    Instance *c = C;
    if (c && lane_covers(&c->lane, INT_IN, vr, nvr)) {
        const int *slot = c->lane.slot[INT_IN];
        for (size_t i = 0; i < nvr; ++i) c->lane.int_in[slot[vr[i]]] = value[i];
        if (nvr) c->lane.dirty = 1;
        return fmi2OK;
    }
    FORWARD(1, F.SetInteger(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, const fmi2Boolean value[])
{
    Instance *c = C;
    FORWARD(1, F.SetBoolean(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[],
                                size_t nvr, const fmi2String value[])
{
    Instance *c = C;
    FORWARD(1, F.SetString(INNER, vr, nvr, value));
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    Instance *c = C;
    FORWARD(0, F.GetFMUstate(INNER, state));
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state)
{
    Instance *c = C;
    FORWARD(1, F.SetFMUstate(INNER, state));
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    Instance *c = C;
    FORWARD(0, F.FreeFMUstate(INNER, state));
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state,
                                             size_t *size)
{
    Instance *c = C;
    FORWARD(0, F.SerializedFMUstateSize(INNER, state, size));
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state,
                                        fmi2Byte serializedState[], size_t size)
{
    Instance *c = C;
    FORWARD(0, F.SerializeFMUstate(INNER, state, serializedState, size));
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component component,
                                          const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *state)
{
    Instance *c = C;
    FORWARD(0, F.DeSerializeFMUstate(INNER, serializedState, size, state));
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component component,
                                               const fmi2ValueReference vUnknown_ref[],
                                               size_t nUnknown,
                                               const fmi2ValueReference vKnown_ref[],
                                               size_t nKnown, const fmi2Real dvKnown[],
                                               fmi2Real dvUnknown[])
{
    Instance *c = C;
    FORWARD(0, F.GetDirectionalDerivative(INNER, vUnknown_ref, nUnknown, vKnown_ref, nKnown,
                                          dvKnown, dvUnknown));
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component component,
                                              const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[],
                                              const fmi2Real value[])
{
    Instance *c = C;
    FORWARD(1, F.SetRealInputDerivatives(INNER, vr, nvr, order, value));
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component,
                                               const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{
    Instance *c = C;
    FORWARD(0, F.GetRealOutputDerivatives(INNER, vr, nvr, order, value));
}

EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *c = C;
    if (c && c->lane.open
            && lane_step(&c->lane, currentCommunicationPoint, communicationStepSize) == 0)
        return fmi2OK;
    /* refused by the slave (or no lane): pythonfmu's layer steps, or logs why it cannot */
    FORWARD(1, F.DoStep(INNER, currentCommunicationPoint, communicationStepSize,
                        noSetFMUStatePriorToCurrentPoint));
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component component)
{
    Instance *c = C;
    FORWARD(1, F.CancelStep(INNER));
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s,
                                fmi2Status *value)
{
    Instance *c = C;
    FORWARD(0, F.GetStatus(INNER, s, value));
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s,
                                    fmi2Real *value)
{
    Instance *c = C;
    FORWARD(0, F.GetRealStatus(INNER, s, value));
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s,
                                       fmi2Integer *value)
{
    Instance *c = C;
    FORWARD(0, F.GetIntegerStatus(INNER, s, value));
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s,
                                       fmi2Boolean *value)
{
    Instance *c = C;
    FORWARD(0, F.GetBooleanStatus(INNER, s, value));
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s,
                                      fmi2String *value)
{
    Instance *c = C;
    FORWARD(0, F.GetStringStatus(INNER, s, value));
}

/* Not FMI: the lane's state for tests and benchmarks: -1 switched off or not available, else
   1 (open) + 2 (outputs current) + 4 (inputs written, not yet read by the slave). */
EXPORT int quadfdiLaneState(fmi2Component component)
{
    const Instance *c = (const Instance *)component;
    if (!c || !g_lane) return -1;
    return c->lane.open + 2 * c->lane.fresh + 4 * c->lane.dirty;
}
