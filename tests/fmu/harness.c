/* A second FMI 2.0 importer, independent of fmpy: loads an FMU's shared library with dlopen, resolves the fmi2
 * functions by name, and steps it over the communication points of an input file.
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

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg,
                   ...) {
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name ? name : "", (int)st, cat ? cat : "", msg ? msg : "");
}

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
    fmi2Integer *yi = (fmi2Integer *)malloc(sizeof(fmi2Integer) * (nouti ? nouti : 1));
    fmi2Integer *pi = (fmi2Integer *)malloc(sizeof(fmi2Integer) * (npari ? npari : 1));
    for (int i = 0; i < npari; i++) pi[i] = pari[i];
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    double wall = 0.0;
    for (int rep = 0; rep < repeat; rep++) {
        fmi2Component c = fmi2Instantiate("harness", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
        if (fmi2SetupExperiment(c, fmi2False, 0.0, rows[0], fmi2False, 0.0) != fmi2OK) return 4;
        if (fmi2EnterInitializationMode(c) != fmi2OK) return 4;
        if (npar && fmi2SetReal(c, vr_par, (size_t)npar, par) != fmi2OK) return 4;
        if (npari && fmi2SetInteger(c, vr_pari, (size_t)npari, pi) != fmi2OK) return 4;
        if (fmi2SetReal(c, vr_in, (size_t)nin, rows + 1) != fmi2OK) return 4;
        if (fmi2ExitInitializationMode(c) != fmi2OK) return 4;
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        if (mode == 0) {
            fmi2GetReal(c, vr_out, (size_t)nout, yo);
            fmi2GetInteger(c, vr_outi, (size_t)nouti, yi);
            for (int j = 0; j < nout; j++) res[j] = yo[j];
            for (int j = 0; j < nouti; j++) res[nout + j] = yi[j];
        }
        for (int i = 0; i < np; i++) {
            double *row = rows + (size_t)i * ncol;
            if (fmi2SetReal(c, vr_in, (size_t)nin, row + 1) != fmi2OK) return 5;
            if (mode == 1) {
                fmi2GetReal(c, vr_out, (size_t)nout, yo);
                fmi2GetInteger(c, vr_outi, (size_t)nouti, yi);
                for (int j = 0; j < nout; j++) res[(size_t)i * nres + j] = yo[j];
                for (int j = 0; j < nouti; j++) res[(size_t)i * nres + nout + j] = yi[j];
            }
            if (i + 1 == np) break;
            double h = row[ncol] - row[0];
            if (fmi2DoStep(c, row[0], h, fmi2True) != fmi2OK) return 5;
            if (mode == 0) {
                fmi2GetReal(c, vr_out, (size_t)nout, yo);
                fmi2GetInteger(c, vr_outi, (size_t)nouti, yi);
                for (int j = 0; j < nout; j++) res[(size_t)(i + 1) * nres + j] = yo[j];
                for (int j = 0; j < nouti; j++) res[(size_t)(i + 1) * nres + nout + j] = yi[j];
            }
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        wall += (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
    FILE *f = fopen(argv[4], "wb");
    if (!f || fwrite(res, sizeof(double), (size_t)np * nres, f) != (size_t)np * nres) return 6;
    fclose(f);
    printf("%.9g\n", wall);
    dlclose(lib);
    return 0;
}
