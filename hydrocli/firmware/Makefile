# The reference firmware.  `make host` builds the Linux device (plant in the loop);
# `make stm32f4` cross-compiles the STM32F405/407 port (arm-none-eabi-gcc, newlib);
# `make stm32f4 PLANT=1` compiles the plant model in (for QEMU's netduinoplus2).
# CONFIG is the folder of hydrocli_config.h (`hydrocli firmware export` writes one here).
CC ?= cc
CONFIG ?= .
BUILD ?= build
WARN = -Wall -Wextra -Wshadow -Wstrict-prototypes
# no contraction into fused multiply-adds: the controller's rounding is kernels.py's
CFLAGS ?= -std=c99 -O2 $(WARN) -ffp-contract=off
CORE = src/crc16.c src/frame.c src/control.c src/fifo.c src/device.c src/firmware.c
HDRS = $(wildcard src/*.h) $(CONFIG)/hydrocli_config.h

ARM_CC ?= arm-none-eabi-gcc
ARM_FLAGS = -std=c99 -O2 $(WARN) -ffp-contract=off -mcpu=cortex-m4 -mthumb -mfloat-abi=hard \
	-mfpu=fpv4-sp-d16 -ffunction-sections -fdata-sections -specs=nano.specs -specs=nosys.specs
PLANT ?= 0

.PHONY: host stm32f4 clean
host: $(BUILD)/hydrocli-fw-host
stm32f4: $(BUILD)/hydrocli-fw-stm32f4.elf

$(BUILD)/hydrocli-fw-host: $(CORE) src/plant.c hal/host/hal_host.c $(HDRS)
	mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -I$(CONFIG) -Isrc -o $@ $(CORE) src/plant.c hal/host/hal_host.c -lm

$(BUILD)/hydrocli-fw-stm32f4.elf: $(CORE) src/plant.c hal/stm32f4/hal_stm32f4.c \
		hal/stm32f4/startup.c hal/stm32f4/stm32f4.ld $(HDRS)
	mkdir -p $(BUILD)
	$(ARM_CC) $(ARM_FLAGS) -DHAL_PLANT=$(PLANT) -I$(CONFIG) -Isrc -Thal/stm32f4/stm32f4.ld \
		-Wl,--gc-sections -o $@ $(CORE) src/plant.c hal/stm32f4/hal_stm32f4.c \
		hal/stm32f4/startup.c -lm

clean:
	rm -rf $(BUILD)
