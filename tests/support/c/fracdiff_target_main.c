#include "fogen_target.h"

int main(void)
{
    fdd_ref sd;
    fdf_ref sf;
    long k;
    char name[32];
    const double r0 = 0.5;
    fdd_ref_init(&sd, r0);
    fdf_ref_init(&sf, (float)r0);
    fgt_print_int("size_d", (long)fdd_ref_size());
    fgt_print_int("size_f", (long)fdf_ref_size());
    for (k = 1; k <= NSAMPLES; ++k) {
        const double tk = (double)k * 0.01;
        const double r = 0.5 + 0.3 * tk - 0.01 * tk * tk + (k >= KJUMP ? 1.0 : 0.0);
        const double yd = fdd_ref_step(&sd, r);
        const float yf = fdf_ref_step(&sf, (float)r);
        if (k % 97 == 0 || k == NSAMPLES) {
            sprintf(name, "d%ld", k);
            fgt_print_f64(name, yd);
            sprintf(name, "f%ld", k);
            fgt_print_f32(name, yf);
        }
    }
    return 0;
}
