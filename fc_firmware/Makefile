# Veg flight-controller firmware: host library (SITL, Python tests), C unit tests, fuzzing,
# and the ATmega328P build. `make -C fc_firmware host|test|avr|size|fuzz`.
CORE_SRC := $(wildcard core/*.c)
GEN := generated
MAVLINK := $(GEN)/mavlink
BUILD := build
WARN := -Wall -Wextra -Werror -Wno-address-of-packed-member -Wshadow -Wdouble-promotion
CFLAGS_COMMON := -std=c99 $(WARN) -Icore -I$(GEN) -I$(MAVLINK)

HOST_CC ?= cc
HOST_CFLAGS := $(CFLAGS_COMMON) -O2 -fPIC -g
HOST_LIB := $(BUILD)/host/libvegfc.so

AVR_CC := avr-gcc
AVR_MCU := atmega328p
# -fno-inline and -mcall-prologues: every float operation is a library call on the AVR, so
# inlined copies cost flash and buy little time (measured: -4 KB against plain -Os -flto).
# -fshort-enums -mstrict-X -fno-gcse -fno-tree-dominator-opts: -574 B together (measured on
# this code with avr-gcc 5.4; GCSE and the dominator pass hoist float loads into registers
# that then spill around the soft-float calls).
# -fno-move-loop-invariants ... -fno-toplevel-reorder: -690 B together, found by a greedy
# search over GCC 5.4's optimisation switches (each kept only if it shrank the image); the
# passes they turn off hoist and copy float values into registers that then spill.
AVR_OPT := -Os -flto -mcall-prologues -fno-inline -ffunction-sections -fdata-sections \
  -fshort-enums -mstrict-X -fno-gcse -fno-tree-dominator-opts \
  -fno-move-loop-invariants -fno-tree-vrp -fno-tree-copy-prop -fno-rerun-cse-after-loop \
  -fno-if-conversion -fno-tree-loop-im -fira-algorithm=priority -fmerge-all-constants \
  -fno-toplevel-reorder
AVR_CFLAGS := $(CFLAGS_COMMON) -DF_CPU=16000000UL $(AVR_OPT) \
  -include hal/avr/fc_platform_avr.h -Wno-double-promotion -Ihal/avr
AVR_LDFLAGS := -Wl,--gc-sections -Wl,--relax
AVR_SRC := $(CORE_SRC) $(wildcard hal/avr/*.c)
AVR_ELF := $(BUILD)/avr/veg_fc.elf
AVR_HEX := $(BUILD)/avr/veg_fc.hex
FLASH_LIMIT := 30720
RAM_LIMIT := 1536

.PHONY: all host test avr size cycles fuzz clean check-generated
all: host test

check-generated:
	@test -f $(MAVLINK)/veg/veg.h || { echo "fc_firmware: MAVLink headers missing: run 'veg dialect generate'" >&2; exit 2; }
	@test -f $(GEN)/gains.h || { echo "fc_firmware: gains.h missing: run 'veg fw gains'" >&2; exit 2; }

host: check-generated $(HOST_LIB)
$(HOST_LIB): $(CORE_SRC) hal/host/fc_host.c $(wildcard core/*.h) hal/host/fc_host.h $(GEN)/gains.h $(MAVLINK)/STAMP
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) -shared -Ihal/host -o $@ $(CORE_SRC) hal/host/fc_host.c -lm

TEST_BINS := $(patsubst tests/%.c,$(BUILD)/tests/%,$(filter-out tests/fuzz_%.c,$(wildcard tests/test_*.c)))
$(BUILD)/tests/%: tests/%.c $(CORE_SRC) hal/host/fc_host.c $(wildcard core/*.h) tests/check.h $(GEN)/gains.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(CFLAGS_COMMON) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
	  -Ihal/host -Itests -o $@ $< $(CORE_SRC) hal/host/fc_host.c -lm
test: check-generated $(TEST_BINS)
	@set -e; for t in $(TEST_BINS); do echo "== $$t"; $$t; done

FUZZ_CC ?= clang
FUZZ_BIN := $(BUILD)/fuzz/fuzz_uart
FUZZ_SECONDS ?= 60
$(FUZZ_BIN): tests/fuzz_uart.c $(CORE_SRC) hal/host/fc_host.c $(wildcard core/*.h)
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(CFLAGS_COMMON) -O1 -g -fsanitize=fuzzer,address,undefined \
	  -fno-sanitize-recover=all -Ihal/host -o $@ $< $(CORE_SRC) hal/host/fc_host.c -lm
fuzz: check-generated $(FUZZ_BIN)
	@mkdir -p $(BUILD)/fuzz/corpus
	$(FUZZ_BIN) -max_total_time=$(FUZZ_SECONDS) -seed=1 -max_len=2048 $(BUILD)/fuzz/corpus

# The ELF is linked even when it overflows the chip (--noinhibit-exec) so that the size
# check can say by how much; the check then fails the build.
avr: check-generated $(AVR_HEX)
$(AVR_ELF): $(AVR_SRC) $(wildcard core/*.h) $(wildcard hal/avr/*.h) $(GEN)/gains.h
	@mkdir -p $(dir $@)
	@$(AVR_CC) -mmcu=$(AVR_MCU) $(AVR_CFLAGS) $(AVR_LDFLAGS) -Wl,--noinhibit-exec -o $@.tmp $(AVR_SRC) -lm 2>$@.log || { cat $@.log; exit 1; }
	@python3 tools/avr_size.py $@.tmp $(FLASH_LIMIT) $(RAM_LIMIT)
	@mv $@.tmp $@
$(AVR_HEX): $(AVR_ELF)
	avr-objcopy -O ihex -R .eeprom $< $@
size: avr

# Cycle counts of the real control step, run in simavr. The bench firmware (hal/avr/bench/)
# feeds synthetic sensor samples to fc_step in flight and marks each step on a port pin;
# the harness counts simulated cycles between marks. Built for the ATmega1284P (same AVR8
# core and instruction timings as the 328P, more flash) while the 328P build is over size.
CYCLES_MCU ?= atmega1284p
CYCLES_ELF := $(BUILD)/avr/veg_fc_bench_$(CYCLES_MCU).elf
CYCLES_HARNESS := $(BUILD)/avr/cycles_harness
$(CYCLES_ELF): $(CORE_SRC) hal/avr/bench/bench_main.c $(wildcard core/*.h) $(GEN)/gains.h
	@mkdir -p $(dir $@)
	$(AVR_CC) -mmcu=$(CYCLES_MCU) $(AVR_CFLAGS) '-DFC_PROFILE_MARK(n)=(*(volatile uint8_t *)0x3E = (n))' \
	  $(AVR_LDFLAGS) -o $@ $(CORE_SRC) hal/avr/bench/bench_main.c -lm
$(CYCLES_HARNESS): hal/avr/bench/cycles_harness.c
	@mkdir -p $(dir $@)
	$(HOST_CC) -std=gnu99 -O2 -Wall -Wextra -Werror -I/usr/include/simavr -o $@ $< -lsimavr -lelf -lm
cycles: check-generated $(CYCLES_ELF) $(CYCLES_HARNESS)
	$(CYCLES_HARNESS) $(CYCLES_ELF) $(CYCLES_MCU)

clean:
	rm -rf $(BUILD)
