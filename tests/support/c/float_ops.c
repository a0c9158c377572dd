#include <math.h>
#include "fogen_target.h"

/* volatile inputs: nothing below may be folded at compile time */
volatile double in_a = 0.3;
volatile double in_b = 3.7;
volatile float in_af = 0.3f;
volatile float in_bf = 3.7f;
volatile double in_tiny = 1.0e-300;
volatile float in_tinyf = 1.0e-30f;
volatile double in_c = -1.11;
volatile float in_cf = -1.11f;
volatile int in_n = 7;

int main(void)
{
    double a = in_a, b = in_b, x = in_a;
    float af = in_af, bf = in_bf, xf = in_af;

    for (int i = 0; i < 60; ++i) {
        x = b * x * (1.0 - x);
        xf = bf * xf * (1.0f - xf);
    }
    fgt_print_f64("logistic_d", x);
    fgt_print_f32("logistic_f", xf);

    fgt_print_f64("add_d", a + b);
    fgt_print_f64("sub_d", a - b);
    fgt_print_f64("mul_d", a * b);
    fgt_print_f64("div_d", a / b);
    fgt_print_f64("sqrt_d", sqrt(b));
    fgt_print_f32("add_f", af + bf);
    fgt_print_f32("sub_f", af - bf);
    fgt_print_f32("mul_f", af * bf);
    fgt_print_f32("div_f", af / bf);
    fgt_print_f32("sqrt_f", sqrtf(bf));

    /* a*b+c with c ~ -a*b: a fused vfma.f32 would give a different
     * result, so this needs -ffp-contract=off on the target */
    fgt_print_f64("muladd_d", in_a * in_b + in_c);
    fgt_print_f32("muladd_f", in_af * in_bf + in_cf);

    /* conversions */
    fgt_print_f64("widen", (double)xf);
    fgt_print_f32("narrow", (float)x);
    fgt_print_f64("int_div_d", (double)in_n / 3.0);
    fgt_print_f32("int_div_f", (float)in_n / 3.0f);

    /* subnormal results: no flush-to-zero on the target FPU */
    fgt_print_f32("subnormal_f", in_tinyf * 1.0e-10f);
    fgt_print_f64("subnormal_d", in_tiny * 1.0e-10);

    /* long sums: rounding error accumulates identically */
    double hd = 0.0;
    float hf = 0.0f;
    for (int k = 1; k <= 2000; ++k) {
        hd += 1.0 / (double)k;
        hf += 1.0f / (float)k;
    }
    fgt_print_f64("harmonic_d", hd);
    fgt_print_f32("harmonic_f", hf);

    /* libm: not correctly rounded on either side, compared in ulps */
    fgt_print_f64("lib_sin_d", sin(b));
    fgt_print_f64("lib_cos_d", cos(x));
    fgt_print_f64("lib_exp_d", exp(a));
    fgt_print_f64("lib_log_d", log(b));
    fgt_print_f32("lib_sin_f", sinf(bf));
    fgt_print_f32("lib_cos_f", cosf(xf));
    fgt_print_f32("lib_exp_f", expf(af));
    fgt_print_f32("lib_log_f", logf(bf));

#ifdef FGT_BARE_METAL
    fgt_print_int("stack_high_water", (long)fgt_stack_high_water());
    fgt_print_int("stack_size", (long)fgt_stack_size());
#endif
    return 0;
}
