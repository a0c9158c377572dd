#include <stdint.h>

int32_t table[4] = {1, 2, 3, 4};   /* .data: 16 bytes */
uint8_t scratch[32];               /* .bss:  32 bytes */

int32_t leaf(int32_t a, int32_t b)
{
    return a * b + 1;
}

int32_t deep(int32_t k)
{
    volatile int32_t buf[64];      /* at least 256 bytes of frame */
    for (int32_t i = 0; i < 64; ++i) {
        buf[i] = k + i;
    }
    scratch[k & 31] = (uint8_t)k;
    return buf[k & 63] + table[k & 3] + scratch[(k + 1) & 31];
}
