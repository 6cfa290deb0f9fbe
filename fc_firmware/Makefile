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
AVR_CFLAGS := $(CFLAGS_COMMON) -mmcu=$(AVR_MCU) -DF_CPU=16000000UL -Os -flto \
  -ffunction-sections -fdata-sections -include hal/avr/fc_platform_avr.h -Wno-double-promotion
AVR_LDFLAGS := -mmcu=$(AVR_MCU) -Wl,--gc-sections -flto -Os
AVR_SRC := $(CORE_SRC) $(wildcard hal/avr/*.c)
AVR_ELF := $(BUILD)/avr/veg_fc.elf
AVR_HEX := $(BUILD)/avr/veg_fc.hex
FLASH_LIMIT := 30720
RAM_LIMIT := 1536

.PHONY: all host test avr size fuzz clean check-generated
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

avr: check-generated $(AVR_HEX)
$(AVR_ELF): $(AVR_SRC) $(wildcard core/*.h) $(wildcard hal/avr/*.h) $(GEN)/gains.h
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -Ihal/avr $(AVR_LDFLAGS) -o $@ $(AVR_SRC) -lm
$(AVR_HEX): $(AVR_ELF)
	avr-objcopy -O ihex -R .eeprom $< $@
size: avr
	@python3 tools/avr_size.py $(AVR_ELF) $(FLASH_LIMIT) $(RAM_LIMIT)

clean:
	rm -rf $(BUILD)
