/*
 * A minimal FMI 2.0 co-simulation host: dlopen an unzipped FMU's Linux binary and run it.
 * Nothing of Python here: the FMU must bring what it needs (tests/test_fmi_hosts.py).
 *
 *   fmi_host DIR MODEL_ID GUID STEPS DT TOKEN...
 *
 * Tokens: pR<vr>=<v> / pI<vr>=<v> a parameter, set before initialization; uR<vr>=<v> /
 * uI<vr>=<v> an input, held constant (set in initialization and before every step); yR<vr> /
 * yI<vr> an output to print; bR<vr>=<v> a bad parameter tried first: initialization is run with
 * it, then fmi2Reset, then the run proper; zerostep: a step of size 0 before the first step.
 *
 * Prints "status <call> <fmi2Status>" for the bad parameter, the reset and the zero step, then
 * one line "y v1 v2 ..." after initialization and after each step (%.17g: exact doubles).
 * Messages of the FMU go to stderr. Exit 0, or 2 for bad arguments, 3 for a failed call.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Component;
typedef unsigned int VR;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} Callbacks;

typedef Component (*InstantiateFn)(const char *, int, const char *, const char *,
                                   const Callbacks *, int, int);
typedef int (*SetupFn)(Component, int, double, double, int, double);
typedef int (*PlainFn)(Component);
typedef int (*SetRealFn)(Component, const VR *, size_t, const double *);
typedef int (*SetIntFn)(Component, const VR *, size_t, const int *);
typedef int (*GetRealFn)(Component, const VR *, size_t, double *);
typedef int (*GetIntFn)(Component, const VR *, size_t, int *);
typedef int (*DoStepFn)(Component, double, double, int);
typedef void (*FreeFn)(Component);

static void logger(void *env, const char *name, int status, const char *category,
                   const char *message, ...)
{
    (void)env;
    fprintf(stderr, "[%d] %s %s: %s\n", status, name ? name : "", category ? category : "",
            message ? message : "");
}

typedef struct { char kind, type; VR vr; double value; } Token;

static void *sym(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "fmi_host: no %s\n", name);
        exit(3);
    }
    return f;
}

#define CHECK(call, what)                                                              \
    do {                                                                               \
        int s_ = (call);                                                               \
        if (s_ > 1) {                                                                  \
            fprintf(stderr, "fmi_host: %s returned %d\n", what, s_);                   \
            return 3;                                                                  \
        }                                                                              \
    } while (0)

static SetRealFn set_real;
static SetIntFn set_int;

static int set_tokens(Component c, const Token *t, int n, char kind)
{
    for (int i = 0; i < n; ++i) {
        if (t[i].kind != kind) continue;
        int s;
        if (t[i].type == 'R') {
            s = set_real(c, &t[i].vr, 1, &t[i].value);
        } else {
            int v = (int)t[i].value;
            s = set_int(c, &t[i].vr, 1, &v);
        }
        if (s > 1) {
            fprintf(stderr, "fmi_host: setting %c%c%u returned %d\n", t[i].kind, t[i].type,
                    t[i].vr, s);
            return 3;
        }
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: fmi_host DIR MODEL_ID GUID STEPS DT TOKEN...\n");
        return 2;
    }
    const char *dir = argv[1], *id = argv[2], *guid = argv[3];
    int steps = atoi(argv[4]);
    double dt = atof(argv[5]);
    int n = 0, zerostep = 0, bad = 0;
    Token *t = calloc((size_t)argc, sizeof *t);
    for (int i = 6; i < argc; ++i) {
        const char *a = argv[i];
        if (strcmp(a, "zerostep") == 0) { zerostep = 1; continue; }
        if (strlen(a) < 3 || !strchr("puyb", a[0]) || (a[1] != 'R' && a[1] != 'I')) {
            fprintf(stderr, "fmi_host: bad token %s\n", a);
            return 2;
        }
        t[n].kind = a[0];
        t[n].type = a[1];
        t[n].vr = (VR)strtoul(a + 2, NULL, 10);
        const char *eq = strchr(a, '=');
        if (a[0] != 'y' && !eq) { fprintf(stderr, "fmi_host: %s needs =value\n", a); return 2; }
        t[n].value = eq ? strtod(eq + 1, NULL) : 0.0;
        bad |= a[0] == 'b';
        ++n;
    }

    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi_host: cannot load %s: %s\n", path, dlerror());
        return 3;
    }
    InstantiateFn instantiate = (InstantiateFn)sym(lib, "fmi2Instantiate");
    SetupFn setup = (SetupFn)sym(lib, "fmi2SetupExperiment");
    PlainFn enter = (PlainFn)sym(lib, "fmi2EnterInitializationMode");
    PlainFn exit_init = (PlainFn)sym(lib, "fmi2ExitInitializationMode");
    PlainFn reset = (PlainFn)sym(lib, "fmi2Reset");
    PlainFn terminate = (PlainFn)sym(lib, "fmi2Terminate");
    set_real = (SetRealFn)sym(lib, "fmi2SetReal");
    set_int = (SetIntFn)sym(lib, "fmi2SetInteger");
    GetRealFn get_real = (GetRealFn)sym(lib, "fmi2GetReal");
    GetIntFn get_int = (GetIntFn)sym(lib, "fmi2GetInteger");
    DoStepFn do_step = (DoStepFn)sym(lib, "fmi2DoStep");
    FreeFn free_instance = (FreeFn)sym(lib, "fmi2FreeInstance");

    Callbacks cb = {logger, calloc, free, NULL, NULL};
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    Component c = instantiate("host", 1 /* fmi2CoSimulation */, guid, uri, &cb, 0, 1);
    if (!c) {
        fprintf(stderr, "fmi_host: fmi2Instantiate failed\n");
        return 3;
    }
    if (bad) {
        if (set_tokens(c, t, n, 'b')) return 3;
        CHECK(setup(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
        CHECK(enter(c), "fmi2EnterInitializationMode");
        printf("status fmi2ExitInitializationMode %d\n", exit_init(c));
        printf("status fmi2Reset %d\n", reset(c));
    }
    if (set_tokens(c, t, n, 'p')) return 3;
    CHECK(setup(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    CHECK(enter(c), "fmi2EnterInitializationMode");
    if (set_tokens(c, t, n, 'u')) return 3;
    CHECK(exit_init(c), "fmi2ExitInitializationMode");
    for (int k = 0; k <= steps; ++k) {
        if (k > 0) {
            if (set_tokens(c, t, n, 'u')) return 3;
            if (zerostep && k == 1) printf("status fmi2DoStep(h=0) %d\n", do_step(c, 0.0, 0.0, 1));
            CHECK(do_step(c, (k - 1) * dt, dt, 1), "fmi2DoStep");
        }
        printf("y");
        for (int i = 0; i < n; ++i) {
            if (t[i].kind != 'y') continue;
            if (t[i].type == 'R') {
                double v;
                CHECK(get_real(c, &t[i].vr, 1, &v), "fmi2GetReal");
                printf(" %.17g", v);
            } else {
                int v;
                CHECK(get_int(c, &t[i].vr, 1, &v), "fmi2GetInteger");
                printf(" %d", v);
            }
        }
        printf("\n");
    }
    CHECK(terminate(c), "fmi2Terminate");
    free_instance(c);
    free(t);
    return 0;
}
