# fogen bare-metal harness: make fragment for QEMU mps2-an386 (Cortex-M4F).
# Same flags as fogen/target.py. Use it as
#
#     FGT_DIR := path/to/templates/target/   # trailing slash
#     include $(FGT_DIR)target.mk
#     app.elf: main.o controller.o $(FGT_HARNESS_OBJS)
#             $(FGT_LINK)
#     run: app.elf
#             $(FGT_QEMU) -kernel app.elf
#
# Objects of this fragment's pattern rules go next to the sources' names
# in the current directory (fgt_*.o for the harness).

FGT_DIR ?= $(dir $(lastword $(MAKEFILE_LIST)))
FGT_CROSS ?= arm-none-eabi-
FGT_CC := $(FGT_CROSS)gcc

FGT_CPU_FLAGS := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
FGT_OPT_FLAGS := -Os -ffunction-sections -fdata-sections -ffp-contract=off -g \
                 -fstack-usage --specs=nano.specs
FGT_HARNESS_CFLAGS := -std=c99 -Wall -Wextra -Werror
FGT_CFLAGS ?= -std=c99 -Wall -Wextra
FGT_CPPFLAGS := -DFGT_BARE_METAL=1 -I$(FGT_DIR)
FGT_LDFLAGS := -nostartfiles -u _printf_float -T$(FGT_DIR)mps2_an386.ld -Wl,--gc-sections
FGT_LDLIBS := -lm

FGT_HARNESS_OBJS := fgt_startup.o fgt_syscalls.o fgt_harness.o

FGT_QEMU := qemu-system-arm -M mps2-an386 -cpu cortex-m4 -nographic -monitor none \
            -serial null -semihosting-config enable=on,target=native

# Link recipe: $(FGT_LINK) inside a rule whose prerequisites are objects.
FGT_LINK = $(FGT_CC) $(FGT_CPU_FLAGS) --specs=nano.specs $(FGT_LDFLAGS) \
           -Wl,-Map=$(@:.elf=.map) $(filter %.o,$^) $(FGT_LDLIBS) -o $@

fgt_startup.o: $(FGT_DIR)startup.S
	$(FGT_CC) $(FGT_CPU_FLAGS) $(FGT_OPT_FLAGS) $(FGT_CPPFLAGS) -c $< -o $@

fgt_%.o: $(FGT_DIR)%.c $(FGT_DIR)fogen_target.h $(FGT_DIR)semihost.h
	$(FGT_CC) $(FGT_CPU_FLAGS) $(FGT_OPT_FLAGS) $(FGT_HARNESS_CFLAGS) $(FGT_CPPFLAGS) -c $< -o $@

%.o: %.c
	$(FGT_CC) $(FGT_CPU_FLAGS) $(FGT_OPT_FLAGS) $(FGT_CFLAGS) $(FGT_CPPFLAGS) $(CPPFLAGS) -c $< -o $@
