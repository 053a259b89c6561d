/* A second FMI importer, independent of fmpy: loads an FMU's shared library with dlopen, resolves the fmi2 (or,
 * compiled with -DFMI3, the fmi3) functions by name, and steps it over the communication points of an input file.
 *
 *   harness LIB.so GUID INPUT.bin OUTPUT.bin MODE [REPEAT]
 *
 * INPUT.bin: int32 n_points, n_in, n_out, n_out_int, n_par, n_par_int; uint32 value references of the inputs,
 * the Real outputs, the Integer outputs, the Real parameters, the Integer parameters; double values of the Real
 * parameters, int32 values of the Integer parameters; then n_points rows of (t, the n_in input values).
 * MODE 0: set the inputs at t, step to the next point, read the outputs there (the order of fmpy's simulate_fmu).
 * MODE 1: set the inputs at t, read the outputs at t, then step (a master that reads after setting).
 * OUTPUT.bin: n_points rows of the Real outputs then the Integer outputs as doubles (row 0: after initialisation
 * in mode 0). REPEAT (default 1) runs the whole simulation that many times; the wall time of the stepping loops
 * [s] is printed on stdout.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifdef FMI3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif

#ifdef FMI3
static void logger(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg) {
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", (int)st, cat ? cat : "", msg ? msg : "");
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg,
                   ...) {
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name ? name : "", (int)st, cat ? cat : "", msg ? msg : "");
}
#endif

#define SYM(T, name)                                                       \
    T name = (T)dlsym(lib, #name);                                         \
    if (!name) { fprintf(stderr, "missing symbol %s\n", #name); return 3; }

static void *read_all(const char *path, size_t *n) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long sz = ftell(f);
    fseek(f, 0, SEEK_SET);
    void *buf = malloc((size_t)sz);
    if (buf && fread(buf, 1, (size_t)sz, f) != (size_t)sz) { free(buf); buf = NULL; }
    fclose(f);
    *n = (size_t)sz;
    return buf;
}

int main(int argc, char **argv) {
    if (argc < 6) { fprintf(stderr, "usage: harness LIB GUID IN OUT MODE [REPEAT]\n"); return 2; }
    int mode = atoi(argv[5]), repeat = argc > 6 ? atoi(argv[6]) : 1;
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
#ifdef FMI3
    SYM(fmi3InstantiateCoSimulationTYPE *, fmi3InstantiateCoSimulation)
    SYM(fmi3FreeInstanceTYPE *, fmi3FreeInstance)
    SYM(fmi3EnterInitializationModeTYPE *, fmi3EnterInitializationMode)
    SYM(fmi3ExitInitializationModeTYPE *, fmi3ExitInitializationMode)
    SYM(fmi3SetFloat64TYPE *, fmi3SetFloat64)
    SYM(fmi3SetInt32TYPE *, fmi3SetInt32)
    SYM(fmi3GetFloat64TYPE *, fmi3GetFloat64)
    SYM(fmi3GetInt32TYPE *, fmi3GetInt32)
    SYM(fmi3DoStepTYPE *, fmi3DoStep)
    SYM(fmi3TerminateTYPE *, fmi3Terminate)
    SYM(fmi3GetVersionTYPE *, fmi3GetVersion)
    if (strncmp(fmi3GetVersion(), "3.", 2) != 0) { fprintf(stderr, "not FMI 3\n"); return 3; }
#define OK fmi3OK
#define SETR(c, vr, n, v) fmi3SetFloat64(c, vr, n, v, n)
#define SETI(c, vr, n, v) fmi3SetInt32(c, vr, n, v, n)
#define GETR(c, vr, n, v) fmi3GetFloat64(c, vr, n, v, n)
#define GETI(c, vr, n, v) fmi3GetInt32(c, vr, n, v, n)
    typedef fmi3Int32 Int;
    typedef fmi3Instance Comp;
#else
    SYM(fmi2InstantiateTYPE *, fmi2Instantiate)
    SYM(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
    SYM(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    SYM(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    SYM(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
    SYM(fmi2SetRealTYPE *, fmi2SetReal)
    SYM(fmi2SetIntegerTYPE *, fmi2SetInteger)
    SYM(fmi2GetRealTYPE *, fmi2GetReal)
    SYM(fmi2GetIntegerTYPE *, fmi2GetInteger)
    SYM(fmi2DoStepTYPE *, fmi2DoStep)
    SYM(fmi2TerminateTYPE *, fmi2Terminate)
    SYM(fmi2GetVersionTYPE *, fmi2GetVersion)
    if (strcmp(fmi2GetVersion(), "2.0") != 0) { fprintf(stderr, "not FMI 2.0\n"); return 3; }
#define OK fmi2OK
#define SETR(c, vr, n, v) fmi2SetReal(c, vr, n, v)
#define SETI(c, vr, n, v) fmi2SetInteger(c, vr, n, v)
#define GETR(c, vr, n, v) fmi2GetReal(c, vr, n, v)
#define GETI(c, vr, n, v) fmi2GetInteger(c, vr, n, v)
    typedef fmi2Integer Int;
    typedef fmi2Component Comp;
#endif
    size_t nbytes;
    char *buf = (char *)read_all(argv[3], &nbytes);
    if (!buf) { fprintf(stderr, "cannot read %s\n", argv[3]); return 2; }
    int32_t *hdr = (int32_t *)buf;
    int np = hdr[0], nin = hdr[1], nout = hdr[2], nouti = hdr[3], npar = hdr[4], npari = hdr[5];
    uint32_t *vrs = (uint32_t *)(hdr + 6);
    uint32_t *vr_in = vrs, *vr_out = vr_in + nin, *vr_outi = vr_out + nout, *vr_par = vr_outi + nouti,
             *vr_pari = vr_par + npar;
    char *p = (char *)(vr_pari + npari);
    double *par = (double *)p;
    p += sizeof(double) * npar;
    int32_t *pari = (int32_t *)p;
    p += sizeof(int32_t) * npari;
    double *rows = (double *)p;
    int ncol = 1 + nin, nres = nout + nouti;
    double *res = (double *)calloc((size_t)np * nres, sizeof(double));
    double *yo = (double *)malloc(sizeof(double) * (nout ? nout : 1));
    Int *yi = (Int *)malloc(sizeof(Int) * (nouti ? nouti : 1));
    Int *pi = (Int *)malloc(sizeof(Int) * (npari ? npari : 1));
    for (int i = 0; i < npari; i++) pi[i] = pari[i];
#ifndef FMI3
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
#endif
    double wall = 0.0;
    for (int rep = 0; rep < repeat; rep++) {
#ifdef FMI3
        Comp c = fmi3InstantiateCoSimulation("harness", argv[2], "", fmi3False, fmi3False, fmi3False, fmi3False,
                                             NULL, 0, NULL, logger, NULL);
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
        if (fmi3EnterInitializationMode(c, fmi3False, 0.0, rows[0], fmi3False, 0.0) != OK) return 4;
#else
        Comp c = fmi2Instantiate("harness", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
        if (fmi2SetupExperiment(c, fmi2False, 0.0, rows[0], fmi2False, 0.0) != OK) return 4;
        if (fmi2EnterInitializationMode(c) != OK) return 4;
#endif
        if (npar && SETR(c, vr_par, (size_t)npar, par) != OK) return 4;
        if (npari && SETI(c, vr_pari, (size_t)npari, pi) != OK) return 4;
        if (SETR(c, vr_in, (size_t)nin, rows + 1) != OK) return 4;
#ifdef FMI3
        if (fmi3ExitInitializationMode(c) != OK) return 4;
#else
        if (fmi2ExitInitializationMode(c) != OK) return 4;
#endif
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        if (mode == 0) {
            GETR(c, vr_out, (size_t)nout, yo);
            GETI(c, vr_outi, (size_t)nouti, yi);
            for (int j = 0; j < nout; j++) res[j] = yo[j];
            for (int j = 0; j < nouti; j++) res[nout + j] = yi[j];
        }
        for (int i = 0; i < np; i++) {
            double *row = rows + (size_t)i * ncol;
            if (SETR(c, vr_in, (size_t)nin, row + 1) != OK) return 5;
            if (mode == 1) {
                GETR(c, vr_out, (size_t)nout, yo);
                GETI(c, vr_outi, (size_t)nouti, yi);
                for (int j = 0; j < nout; j++) res[(size_t)i * nres + j] = yo[j];
                for (int j = 0; j < nouti; j++) res[(size_t)i * nres + nout + j] = yi[j];
            }
            if (i + 1 == np) break;
            double h = row[ncol] - row[0];
#ifdef FMI3
            {
                fmi3Boolean ev, term, early;
                fmi3Float64 last;
                if (fmi3DoStep(c, row[0], h, fmi3True, &ev, &term, &early, &last) != OK) return 5;
            }
#else
            if (fmi2DoStep(c, row[0], h, fmi2True) != OK) return 5;
#endif
            if (mode == 0) {
                GETR(c, vr_out, (size_t)nout, yo);
                GETI(c, vr_outi, (size_t)nouti, yi);
                for (int j = 0; j < nout; j++) res[(size_t)(i + 1) * nres + j] = yo[j];
                for (int j = 0; j < nouti; j++) res[(size_t)(i + 1) * nres + nout + j] = yi[j];
            }
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        wall += (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
#ifdef FMI3
        fmi3Terminate(c);
        fmi3FreeInstance(c);
#else
        fmi2Terminate(c);
        fmi2FreeInstance(c);
#endif
    }
    FILE *f = fopen(argv[4], "wb");
    if (!f || fwrite(res, sizeof(double), (size_t)np * nres, f) != (size_t)np * nres) return 6;
    fclose(f);
    printf("%.9g\n", wall);
    dlclose(lib);
    return 0;
}
