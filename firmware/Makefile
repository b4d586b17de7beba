# labkit firmware: host tests of the portable core, the Arduino (ATmega328P) build, the
# F28335 control path built for the host against stub TI headers, and the simavr harness.
#
#   make -C firmware          build everything
#   make -C firmware test     build everything and run every test; last line "N passed, M failed"
#   make -C firmware sync     copy firmware/core into the Arduino sketch folder
#   make -C firmware golden   regenerate the golden headers in tests/golden (labkit export)
#   make -C firmware size     flash/RAM use of the Arduino ELF
#   make -C firmware arduino PARAMS=FILE.h
#                             the sketch built with that generated header instead of
#                             arduino/labkit_fw/labkit_params.h, into build/params/NAME/
#                             (NAME: the header's file name without .h; or B=DIR);
#                             a header exported for another rate stops the build (#error)

# PARAMS: a header path, absolute, relative to the directory make was started from, or to
# firmware/
ifdef PARAMS
PARAMS_H := $(firstword $(wildcard $(filter /%,$(PARAMS)) $(PWD)/$(PARAMS) $(CURDIR)/$(PARAMS)))
ifeq ($(PARAMS_H),)
$(error PARAMS=$(PARAMS): no such header (give a path relative to $(PWD), or an absolute one))
endif
B        ?= build/params/$(basename $(notdir $(PARAMS_H)))
PARAMS_DEF := -DLK_PARAMS_FILE='"$(abspath $(PARAMS_H))"'
# which header the objects in $(B) were built with: a new PARAMS path rebuilds them
PARAMS_STAMP := $(B)/params-path.txt
$(shell mkdir -p $(B) && { [ "$$(cat $(PARAMS_STAMP) 2>/dev/null)" = "$(abspath $(PARAMS_H))" ] || echo "$(abspath $(PARAMS_H))" > $(PARAMS_STAMP); })
else
B        := build
PARAMS_DEF :=
endif
PYTHON   ?= python3
CC       ?= gcc
# the host builds of the core run under AddressSanitizer and UBSan (any finding aborts the
# test program: no summary line, counted as a failure); SAN= builds them without
SAN      ?= -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
HOSTCFLAGS := -std=c99 -Wall -Wextra -Werror -ffp-contract=off -O2 -g $(SAN)
# the bounded parser fuzz: lines fed to lk_dev_rx (tests/fuzz_parser.c), a fixed seed
FUZZ_LINES ?= 1000000
FUZZ_SEED  ?= 1
CORE_SRC := core/lk_ctrl.c core/lk_link.c core/lk_dev.c core/lk_q15.c
CORE_HDR := core/lk_config.h core/lk_ctrl.h core/lk_link.h core/lk_dev.h core/lk_q15.h

# ---------------------------------------------------------------- AVR
AVRCC    := avr-gcc
AVRCXX   := avr-g++
MCU      := atmega328p
F_CPU    := 16000000UL
# AVRDEFS: extra build-time settings of the sketch, e.g. -DLK_BAUD=500000 -DLK_RATE_HZ_BOARD=2000
AVRDEFS  ?=
AVRFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -Wall -Wextra -ffunction-sections -fdata-sections \
            -ffp-contract=off -DDECIMAL_DIG=__DECIMAL_DIG__ $(AVRDEFS)
AVRLD    := -mmcu=$(MCU) -Wl,--gc-sections
SKETCH   := arduino/labkit_fw
SKETCH_CORE := $(addprefix $(SKETCH)/,$(notdir $(CORE_SRC) $(CORE_HDR)))
ARDUINO  ?= /usr/share/arduino/hardware/arduino/avr
ACORE    := $(ARDUINO)/cores/arduino
AVARIANT := $(ARDUINO)/variants/standard

# ---------------------------------------------------------------- what this machine has
# Without the AVR toolchain, simavr or Debian's Arduino core, `make test` builds and runs the
# host tests and names what it skipped with the Debian packages that bring it
# (tests/run_tests.sh; under CI a skip is a failure).
HAVE_AVR    := $(if $(shell command -v $(AVRCC) 2>/dev/null),$(if $(shell command -v $(AVRCXX) 2>/dev/null),$(if $(shell command -v avr-size 2>/dev/null),yes)))
HAVE_SIMAVR := $(if $(shell pkg-config --exists simavr 2>/dev/null && pkg-config --exists libelf 2>/dev/null && echo yes),yes)
HAVE_ACORE  := $(if $(wildcard $(ACORE)/Arduino.h),yes)
export LK_HAVE_AVR=$(HAVE_AVR)
export LK_HAVE_SIMAVR=$(HAVE_SIMAVR)
export LK_HAVE_ACORE=$(HAVE_ACORE)

# ---------------------------------------------------------------- simavr
SIMCFLAGS := -std=gnu99 -Wall -Wextra -Werror -O2 -g $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIMLIBS   := $(shell pkg-config --libs simavr 2>/dev/null || echo -lsimavr) -lelf -lutil -lm

GOLDEN_H  := $(sort $(wildcard tests/golden/*.h))

.PHONY: all host arduino arduino-core f28335 sim fast test sync golden size flash clean

PORT ?= /dev/ttyACM0

# the parts this machine can build (the others are named by `make test`)
BUILDABLE := host f28335 $(if $(HAVE_AVR),arduino) $(if $(HAVE_AVR),$(if $(HAVE_ACORE),arduino-core)) \
             $(if $(HAVE_SIMAVR),sim)

all: $(BUILDABLE)

# ---------------------------------------------------------------- host tests of the core
$(B)/host/golden_table.h: $(GOLDEN_H) Makefile
	@mkdir -p $(@D)
	@{ for h in $(GOLDEN_H); do n=$$(basename $$h .h); echo "extern const lk_defaults g_$$n;"; done; \
	   printf '#define GOLDEN_TABLE'; \
	   for h in $(GOLDEN_H); do n=$$(basename $$h .h); printf ' {&g_%s, "%s"},' $$n $$n; done; echo; } > $@

$(B)/host/golden_%.o: tests/golden/%.h tests/golden_wrap.c $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(HOSTCFLAGS) -DGOLDEN_HEADER='"golden/$*.h"' -DGOLDEN_NAME=g_$* -c tests/golden_wrap.c -o $@

GOLDEN_O := $(patsubst tests/golden/%.h,$(B)/host/golden_%.o,$(GOLDEN_H))

$(B)/host/test_core: tests/test_core.c tests/test_golden.c tests/lk_test.h $(CORE_SRC) $(CORE_HDR) $(GOLDEN_O) $(B)/host/golden_table.h
	$(CC) $(HOSTCFLAGS) -I$(B)/host tests/test_core.c tests/test_golden.c $(CORE_SRC) $(GOLDEN_O) -lm -o $@

$(B)/host/test_q15: tests/test_q15.c tests/q15_golden.h tests/lk_test.h core/lk_q15.c core/lk_q15.h core/lk_ctrl.c $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(HOSTCFLAGS) tests/test_q15.c core/lk_q15.c core/lk_ctrl.c -o $@

$(B)/host/fuzz_parser: tests/fuzz_parser.c tests/lk_test.h $(CORE_SRC) $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(HOSTCFLAGS) -Icore tests/fuzz_parser.c $(CORE_SRC) -lm -o $@

host: $(B)/host/test_core $(B)/host/test_q15 $(B)/host/fuzz_parser

# ---------------------------------------------------------------- Arduino
sync: $(SKETCH_CORE)

$(SKETCH)/%: core/%
	cp $< $@

# bare avr-gcc build (the ELF that runs in simavr)
AVR_OBJ := $(B)/avr/labkit_fw.o $(B)/avr/main_bare.o $(B)/avr/stack_paint.o \
           $(patsubst core/%.c,$(B)/avr/%.o,$(CORE_SRC))

SKETCH_PARAMS := $(if $(PARAMS_H),$(PARAMS_H) $(PARAMS_STAMP),$(SKETCH)/labkit_params.h)

$(B)/avr/labkit_fw.o: $(SKETCH)/labkit_fw.ino $(SKETCH)/board.h $(SKETCH_PARAMS) $(SKETCH_CORE)
	@mkdir -p $(@D)
	$(AVRCXX) $(AVRFLAGS) $(PARAMS_DEF) -x c++ -I$(SKETCH) -c $< -o $@

$(B)/avr/main_bare.o: arduino/main_bare.cpp
	@mkdir -p $(@D)
	$(AVRCXX) $(AVRFLAGS) -c $< -o $@

$(B)/avr/stack_paint.o: arduino/stack_paint.c
	@mkdir -p $(@D)
	$(AVRCC) $(AVRFLAGS) -std=gnu99 -c $< -o $@

$(B)/avr/%.o: $(SKETCH)/%.c $(SKETCH_CORE)
	@mkdir -p $(@D)
	$(AVRCC) $(AVRFLAGS) -std=c99 -Werror -c $< -o $@

$(B)/avr/labkit_fw.elf: $(AVR_OBJ)
	$(AVRCC) $(AVRLD) $(AVR_OBJ) -o $@

$(B)/avr/labkit_fw.hex: $(B)/avr/labkit_fw.elf
	avr-objcopy -O ihex -R .eeprom $< $@

$(B)/avr/stack_end.txt: $(B)/avr/labkit_fw.elf
	avr-nm $< | awk '$$3 == "_end" {print $$1}' > $@

arduino: $(B)/avr/labkit_fw.elf $(B)/avr/labkit_fw.hex $(B)/avr/stack_end.txt

# the same sketch linked with Debian's arduino-core-avr, as the Arduino IDE builds it
ACORE_SRC := $(wildcard $(ACORE)/*.c) $(wildcard $(ACORE)/*.cpp)
ACORE_OBJ := $(patsubst $(ACORE)/%,$(B)/avr-core/core/%.o,$(ACORE_SRC))
ACFLAGS   := $(AVRFLAGS) -DARDUINO=10819 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR -I$(ACORE) -I$(AVARIANT) -w

$(B)/avr-core/core/%.o: $(ACORE)/%
	@mkdir -p $(@D)
	$(if $(filter %.cpp,$<),$(AVRCXX) -std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics,$(AVRCC) -std=gnu11) $(ACFLAGS) -c $< -o $@

$(B)/avr-core/core.a: $(ACORE_OBJ)
	rm -f $@
	avr-ar rcs $@ $^

$(B)/avr-core/labkit_fw.ino.cpp: $(SKETCH)/labkit_fw.ino
	@mkdir -p $(@D)
	{ echo '#include <Arduino.h>'; echo '#line 1 "labkit_fw.ino"'; cat $<; } > $@

$(B)/avr-core/labkit_fw.elf: $(B)/avr-core/labkit_fw.ino.cpp $(SKETCH_CORE) $(SKETCH)/board.h $(SKETCH_PARAMS) $(B)/avr-core/core.a
	$(AVRCXX) -std=gnu++11 $(ACFLAGS) $(PARAMS_DEF) -fno-exceptions -fno-threadsafe-statics -I$(SKETCH) -c $< -o $(B)/avr-core/sketch.o
	for f in $(notdir $(CORE_SRC)); do \
	  $(AVRCC) $(AVRFLAGS) -std=c99 -I$(SKETCH) -c $(SKETCH)/$$f -o $(B)/avr-core/$${f%.c}.o || exit 1; done
	$(AVRCC) $(AVRLD) $(B)/avr-core/sketch.o $(patsubst core/%.c,$(B)/avr-core/%.o,$(CORE_SRC)) $(B)/avr-core/core.a -lm -o $@

arduino-core: $(B)/avr-core/labkit_fw.elf

# the fast link: the sketch at 2 kHz and 500000 baud (exact at 16 MHz, UBRR 3) with the PI
# exported for 2 kHz (sim/pid_2khz.h, written by make golden), into $(B)/fast2k; lk_sim's
# stream mode checks that a 10 s stream at 2 kHz loses no frame
FAST_B := $(B)/fast2k
# and the same PI as a Q15 header (export --fixed-point: sim/pid_q15_2khz.h), into $(B)/q15-2k
Q15_B := $(B)/q15-2k
fast:
	@$(MAKE) -s arduino PARAMS=sim/pid_2khz.h B=$(FAST_B) AVRDEFS="-DLK_RATE_HZ_BOARD=2000 -DLK_BAUD=500000ul"
	@$(MAKE) -s arduino PARAMS=sim/pid_q15_2khz.h B=$(Q15_B) AVRDEFS="-DLK_RATE_HZ_BOARD=2000 -DLK_BAUD=500000ul"

flash: $(B)/avr/labkit_fw.hex
	avrdude -p atmega328p -c arduino -P $(PORT) -b 115200 -D -U flash:w:$<:i

size: $(B)/avr/labkit_fw.elf
	avr-size -C --mcu=$(MCU) $<

# ---------------------------------------------------------------- F28335 (host build)
F28_SRC := f28335/main.c f28335/lk_f28335.c
$(B)/f28335/test_f28335: $(F28_SRC) f28335/board.h f28335/lk_f28335.h f28335/labkit_params.h f28335/host/DSP2833x_Device.h f28335/host/test_f28335.c $(CORE_SRC) $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(HOSTCFLAGS) -DLK_F28335_HOST -If28335/host -If28335 -Icore f28335/lk_f28335.c f28335/host/test_f28335.c $(CORE_SRC) -lm -o $@

# the same control path with a header exported for 20 kHz on a board built for 20 kHz: CPU
# timer 0 is programmed from the header's LK_RATE_HZ (period 150 MHz / 20 kHz - 1 = 7499)
F28_RATE_H := tests/golden/rst_sk.h
$(B)/f28335/test_f28335_rate: $(F28_SRC) f28335/board.h f28335/lk_f28335.h $(F28_RATE_H) f28335/host/DSP2833x_Device.h f28335/host/test_f28335.c $(CORE_SRC) $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(HOSTCFLAGS) -DLK_F28335_HOST -DLK_F28_RATE_HZ=20000 -DLK_PARAMS_FILE='"$(abspath $(F28_RATE_H))"' \
	  -DLK_TEST_EXPECT_PRD=7499ul -If28335/host -If28335 -Icore f28335/lk_f28335.c f28335/host/test_f28335.c $(CORE_SRC) -lm -o $@

f28335: $(B)/f28335/test_f28335 $(B)/f28335/test_f28335_rate

# ---------------------------------------------------------------- simavr harness
$(B)/sim/lk_sim: sim/lk_sim.c $(CORE_SRC) $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(SIMCFLAGS) -Icore sim/lk_sim.c core/lk_link.c -o $@ $(SIMLIBS)

sim: $(B)/sim/lk_sim

# ---------------------------------------------------------------- tests
golden:
	$(PYTHON) tests/make_golden.py tests/golden --defaults

test: all $(if $(HAVE_AVR),fast)
	@FUZZ_LINES=$(FUZZ_LINES) FUZZ_SEED=$(FUZZ_SEED) sh tests/run_tests.sh $(B) "$(PYTHON)"

clean:
	rm -rf $(B)
