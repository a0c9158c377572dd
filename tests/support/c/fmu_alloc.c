/* Heap calls of an FMU's doStep (tests/test_fmu.py): this program defines malloc, calloc,
 * realloc and free (forwarding to glibc's __libc_*), so every heap call of the FMU's shared
 * library, loaded with dlopen, is counted. It instantiates the FMU (FMI @FMI@), starts it, and
 * counts the heap calls of @STEPS@ communication steps with inputs that change every step.
 * Output: "instantiate <calls>", "steps <calls>", "last <value of the first output>". */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmi@FMI@FunctionTypes.h"

extern void *__libc_malloc(size_t size);
extern void *__libc_calloc(size_t count, size_t size);
extern void *__libc_realloc(void *p, size_t size);
extern void __libc_free(void *p);

static unsigned long heap_calls = 0;

void *malloc(size_t size) { ++heap_calls; return __libc_malloc(size); }
void *calloc(size_t count, size_t size) { ++heap_calls; return __libc_calloc(count, size); }
void *realloc(void *p, size_t size) { ++heap_calls; return __libc_realloc(p, size); }
void free(void *p) { if (p != NULL) { ++heap_calls; } __libc_free(p); }

static const unsigned int inputs[] = { @INPUTS@ };
static const unsigned int output = @OUTPUT@;
#define N_INPUTS (sizeof inputs / sizeof inputs[0])

static void *symbol(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (p == NULL) {
        fprintf(stderr, "missing %s\n", name);
    }
    return p;
}

#if @FMI@ == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env; (void)name; (void)category;
    fprintf(stderr, "log %d: %s\n", (int)status, message);
}
#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env; (void)category;
    fprintf(stderr, "log %d: %s\n", (int)status, message);
}
#endif

#if @FMI@ == 2
static fmi2SetRealTYPE *set_real;
static fmi2GetRealTYPE *get_real;
static fmi2DoStepTYPE *do_step;
static fmi2Component instance;

/* instantiate (the heap calls counted) and start; 0 on success */
static int start(void *lib)
{
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
    static const fmi2CallbackFunctions callbacks = { logger, calloc, free, NULL, NULL };
    unsigned long before = heap_calls;
    set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
    get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
    do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
    instance = instantiate("alloc", fmi2CoSimulation, "@TOKEN@", "", &callbacks, fmi2False, fmi2False);
    printf("instantiate %lu\n", heap_calls - before);
    return instance == NULL || setup(instance, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK
        || enter(instance) != fmi2OK || exit_init(instance) != fmi2OK;
}

/* set the inputs, one communication step from t, read the output; 0 on success */
static int step_once(const double *values, double t, double h, double *out)
{
    return set_real(instance, inputs, N_INPUTS, values) != fmi2OK
        || do_step(instance, t, h, fmi2True) > fmi2Warning || get_real(instance, &output, 1, out) != fmi2OK;
}
#else
static fmi3SetFloat64TYPE *set_real;
static fmi3GetFloat64TYPE *get_real;
static fmi3DoStepTYPE *do_step;
static fmi3Instance instance;

static int start(void *lib)
{
    fmi3InstantiateCoSimulationTYPE *instantiate = (fmi3InstantiateCoSimulationTYPE *)symbol(lib, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)symbol(lib, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_init = (fmi3ExitInitializationModeTYPE *)symbol(lib, "fmi3ExitInitializationMode");
    unsigned long before = heap_calls;
    set_real = (fmi3SetFloat64TYPE *)symbol(lib, "fmi3SetFloat64");
    get_real = (fmi3GetFloat64TYPE *)symbol(lib, "fmi3GetFloat64");
    do_step = (fmi3DoStepTYPE *)symbol(lib, "fmi3DoStep");
    instance = instantiate("alloc", "@TOKEN@", "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, logger,
                           NULL);
    printf("instantiate %lu\n", heap_calls - before);
    return instance == NULL || enter(instance, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK
        || exit_init(instance) != fmi3OK;
}

static int step_once(const double *values, double t, double h, double *out)
{
    fmi3Boolean event, terminate, early;
    fmi3Float64 reached;
    return set_real(instance, inputs, N_INPUTS, values, N_INPUTS) != fmi3OK
        || do_step(instance, t, h, fmi3True, &event, &terminate, &early, &reached) > fmi3Warning
        || get_real(instance, &output, 1, out, 1) != fmi3OK;
}
#endif

int main(int argc, char **argv)
{
    const double h = @H@;
    unsigned long before, k;
    double values[N_INPUTS], last = 0.0;
    size_t j;
    void *lib;
    if (argc != 2 || (lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL)) == NULL) {
        fprintf(stderr, "usage: fmu_alloc LIBRARY (%s)\n", dlerror());
        return 2;
    }
    if (start(lib) != 0) {
        return 3;
    }
    before = heap_calls;
    for (k = 0; k < @STEPS@; ++k) {
        for (j = 0; j < N_INPUTS; ++j) {
            values[j] = 0.5 * sin(0.37 * (double)k * h + (double)j);
        }
        if (step_once(values, (double)k * h, h, &last) != 0) {
            return 4;
        }
    }
    printf("steps %lu\n", heap_calls - before);
    printf("last %.17g\n", last);
    return 0;
}
