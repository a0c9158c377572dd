#include <stdint.h>
#include "fogen_target.h"

int32_t leaf(int32_t a, int32_t b);
int32_t deep(int32_t k);
volatile int32_t in_k = 5;

int main(void)
{
    fgt_print_int("deep", (long)deep(in_k));
    fgt_print_int("leaf", (long)leaf(in_k, 3));
    fgt_print_int("stack_high_water", (long)fgt_stack_high_water());
    return 0;
}
