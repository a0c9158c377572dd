#include <stdio.h>
#include <stdlib.h>

int main(void)
{
    printf("partial line, no newline");
#if MODE == 1
    return 7;
#elif MODE == 2
    exit(42);
#elif MODE == 3
    abort();
#elif MODE == 4
    __asm__ volatile("udf #0");
    return 0;
#else
    return 0;
#endif
}
