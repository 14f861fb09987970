/*
 * Minimal FMI 2.0 co-simulation host with no Python in the process, as most
 * FMI tools are (tests/test_native_host.py compiles and runs it).
 *
 * usage: host SO RESOURCES_DIR GUID VR_IN VALUE_IN N_STEPS STEP VR_OUTS CYCLES
 *             [reload|threads] [nullres] [misuse] [der=VR:ORDER:VALUE ...]
 *   SO          binaries/linux64/<modelIdentifier>.so of an extracted FMU
 *   VR_OUTS     comma-separated value references of Real outputs
 *   CYCLES      instantiate ... freeInstance cycles in this one process
 *   reload      dlclose and dlopen the library again between cycles (as
 *               some tools, fmpy among them, do)
 *   threads     run each cycle in a new thread that ends with the cycle (the
 *               first fmi2Instantiate, which starts Python, included)
 *   nullres     fmi2Instantiate with fmuResourceLocation = NULL
 *   misuse      before the first step, fmi2GetReal of a value reference no
 *               FMU has and a doStep back in time: each must return
 *               fmi2Error (else exit 7), and the run then goes on as usual
 *   der=...     fmi2SetRealInputDerivatives(VR, ORDER, VALUE) before every
 *               fmi2DoStep (up to 8, as a master that interpolates inputs)
 * stdout: CSV "cycle,step,time,<VR_OUTS...>" with %.17g values.
 * exit: 0 ok, 2 dlopen failed, 3 missing function, 4 instantiate failed,
 *       5 an FMI call failed, 6 no thread, 7 a misuse was not fmi2Error, 1 usage.
 */
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[fmu %s status=%d %s] ", instance ? instance : "?", (int)status,
            category ? category : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static void *sym(void *h, const char *name) {
    void *f = dlsym(h, name);
    if (!f) {
        fprintf(stderr, "host: missing %s: %s\n", name, dlerror());
        exit(3);
    }
    return f;
}

/* file URI with percent-encoding of everything but unreserved characters and '/' */
static void to_uri(const char *path, char *out, size_t len) {
    size_t n = (size_t)snprintf(out, len, "file://");
    for (const unsigned char *p = (const unsigned char *)path; *p && n + 4 < len; p++) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
            strchr("/-._~", *p))
            out[n++] = (char)*p;
        else
            n += (size_t)snprintf(out + n, len - n, "%%%02X", *p);
    }
    out[n] = 0;
}

#define CHECK(call)                                                          \
    do {                                                                     \
        fmi2Status st_ = (call);                                             \
        if (st_ > fmi2Warning) {                                             \
            fprintf(stderr, "host: %s returned status %d\n", #call, (int)st_); \
            exit(5);                                                         \
        }                                                                    \
    } while (0)

struct run {
    const char *so, *uri, *guid;
    fmi2ValueReference vr_in, vr_out[256];
    fmi2Real value, h;
    size_t nout, nder;
    fmi2ValueReference der_vr[8];
    fmi2Integer der_order[8];
    fmi2Real der_value[8];
    int nsteps, reload, cyc, nullres, misuse;
    void *lib;
};

static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

/* one instantiate ... freeInstance cycle; exits the process on failure */
static void *cycle(void *arg) {
    struct run *r = arg;
    if (r->lib && r->reload) {
        dlclose(r->lib);
        r->lib = NULL;
    }
    if (!r->lib) r->lib = dlopen(r->so, RTLD_NOW | RTLD_LOCAL);
    if (!r->lib) {
        fprintf(stderr, "host: dlopen failed: %s\n", dlerror());
        exit(2);
    }
    void *lib = r->lib;
    fmi2GetVersionTYPE *getVersion = sym(lib, "fmi2GetVersion");
    fmi2GetTypesPlatformTYPE *getTypesPlatform = sym(lib, "fmi2GetTypesPlatform");
    fmi2InstantiateTYPE *instantiate = sym(lib, "fmi2Instantiate");
    fmi2FreeInstanceTYPE *freeInstance = sym(lib, "fmi2FreeInstance");
    fmi2SetupExperimentTYPE *setupExperiment = sym(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enterInit = sym(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exitInit = sym(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *setReal = sym(lib, "fmi2SetReal");
    fmi2GetRealTYPE *getReal = sym(lib, "fmi2GetReal");
    fmi2DoStepTYPE *doStep = sym(lib, "fmi2DoStep");
    fmi2SetRealInputDerivativesTYPE *setDer =
        r->nder ? sym(lib, "fmi2SetRealInputDerivatives") : NULL;
    fmi2TerminateTYPE *terminate = sym(lib, "fmi2Terminate");
    fprintf(stderr, "host: FMI %s, platform %s\n", getVersion(), getTypesPlatform());

    char name[64];
    snprintf(name, sizeof name, "host%d", r->cyc);
    fmi2Component c = instantiate(name, fmi2CoSimulation, r->guid, r->nullres ? NULL : r->uri,
                                  &cb, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "host: fmi2Instantiate returned NULL (cycle %d)\n", r->cyc);
        exit(4);
    }
    CHECK(setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(enterInit(c));
    CHECK(exitInit(c));
    CHECK(setReal(c, &r->vr_in, 1, &r->value));
    fmi2Real t = 0.0, y[256];
    if (r->misuse) {
        fmi2ValueReference bad = 0x7fffffffu;
        fmi2Status st1 = getReal(c, &bad, 1, y);
        fmi2Status st2 = doStep(c, -1.0, r->h, fmi2True);
        if (st1 != fmi2Error || st2 != fmi2Error) {
            fprintf(stderr, "host: misuse returned %d and %d, not fmi2Error\n", (int)st1,
                    (int)st2);
            exit(7);
        }
    }
    for (int k = 1; k <= r->nsteps; k++) {
        if (setDer) CHECK(setDer(c, r->der_vr, r->nder, r->der_order, r->der_value));
        CHECK(doStep(c, t, r->h, fmi2True));
        t = k * r->h;
        CHECK(getReal(c, r->vr_out, r->nout, y));
        printf("%d,%d,%.17g", r->cyc, k, t);
        for (size_t i = 0; i < r->nout; i++) printf(",%.17g", y[i]);
        printf("\n");
    }
    CHECK(terminate(c));
    freeInstance(c);
    return NULL;
}

int main(int argc, char **argv) {
    static struct run r;
    const char *mode = "";
    int bad = argc < 10;
    for (int i = 10; i < argc && !bad; i++) {
        unsigned vr;
        int order;
        double v;
        if (!strcmp(argv[i], "reload") || !strcmp(argv[i], "threads"))
            mode = argv[i];
        else if (!strcmp(argv[i], "nullres"))
            r.nullres = 1;
        else if (!strcmp(argv[i], "misuse"))
            r.misuse = 1;
        else if (r.nder < 8 && sscanf(argv[i], "der=%u:%d:%lf", &vr, &order, &v) == 3) {
            r.der_vr[r.nder] = vr;
            r.der_order[r.nder] = order;
            r.der_value[r.nder++] = v;
        } else
            bad = 1;
    }
    if (bad) {
        fprintf(stderr, "usage: %s SO RESOURCES GUID VR_IN VALUE N STEP VR_OUTS CYCLES "
                "[reload|threads] [nullres] [misuse] [der=VR:ORDER:VALUE ...]\n", argv[0]);
        return 1;
    }
    static char uri[8192];
    to_uri(argv[2], uri, sizeof uri);
    r.so = argv[1];
    r.uri = uri;
    r.guid = argv[3];
    r.vr_in = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    r.value = strtod(argv[5], NULL);
    r.nsteps = atoi(argv[6]);
    r.h = strtod(argv[7], NULL);
    int cycles = atoi(argv[9]);
    char *outs = strdup(argv[8]);
    for (char *t = strtok(outs, ","); t && r.nout < 256; t = strtok(NULL, ","))
        r.vr_out[r.nout++] = (fmi2ValueReference)strtoul(t, NULL, 10);
    r.reload = !strcmp(mode, "reload");

    printf("cycle,step,time");
    for (size_t i = 0; i < r.nout; i++) printf(",%u", r.vr_out[i]);
    printf("\n");
    for (r.cyc = 0; r.cyc < cycles; r.cyc++) {
        if (!strcmp(mode, "threads")) {
            pthread_t th;
            if (pthread_create(&th, NULL, cycle, &r) != 0) return 6;
            pthread_join(th, NULL);
        } else {
            cycle(&r);
        }
    }
    fflush(stdout);
    free(outs);
    return 0;
}
