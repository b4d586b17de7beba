#!/bin/sh
# Runs every firmware test and sums their "N passed, M failed" lines; prints the total last.
# Usage: sh tests/run_tests.sh BUILD_DIR PYTHON
B=${1:-build}
PY=${2:-python3}
total_p=0
total_f=0
tally() { # $1 = name, $2 = output of a test program (not a pipe: the sums must persist)
    out=$2
    printf '%s\n' "$out" | sed "s/^/[$1] /"
    last=$(printf '%s\n' "$out" | grep -E '^[0-9]+ passed, [0-9]+ failed$' | tail -n 1)
    if [ -z "$last" ]; then
        echo "[$1] no summary line: counted as 1 failure"
        total_f=$((total_f + 1))
        return
    fi
    p=${last%% passed*}
    f=${last#*, }
    f=${f%% failed}
    total_p=$((total_p + p))
    total_f=$((total_f + f))
}

# What this machine lacks (the Makefile sets LK_HAVE_*): those parts are skipped, named with
# the Debian packages that bring them; under CI (CI set) a skip is a failure, as in pytest.
skipped=""
skip() { # $1 = part, $2 = what is missing, $3 = Debian packages
    if [ -n "$CI" ]; then
        echo "[skip] FAIL $1: $2 is missing (CI is set: a skip is a failure); apt-get install $3"
        total_f=$((total_f + 1))
    else
        echo "[skip] $1: $2 is missing; apt-get install $3"
    fi
    skipped="${skipped:+$skipped; }$1"
}
AVR_PKGS="gcc-avr avr-libc binutils-avr"
SIM_PKGS="simavr libsimavr-dev libelf-dev pkg-config"
[ -n "$LK_HAVE_AVR" ] || skip "AVR ELF (size, rate check)" "the AVR toolchain (avr-gcc, avr-g++, avr-size)" "$AVR_PKGS"
[ -n "$LK_HAVE_SIMAVR" ] || skip "simavr runs" "simavr (pkg-config simavr and libelf)" "$SIM_PKGS"
[ -n "$LK_HAVE_ACORE" ] || skip "arduino-core build" "Debian's Arduino core (/usr/share/arduino/hardware/arduino/avr)" "arduino-core-avr"
[ -n "$LK_HAVE_AVR" ] || [ -z "$LK_HAVE_SIMAVR" ] || skip "simavr runs" "the AVR toolchain (the ELF simavr runs)" "$AVR_PKGS"

# 1. host unit tests of the core + golden vectors exported by labkit (AddressSanitizer and
#    UBSan: any finding aborts the program, which then has no summary line)
tally core "$("$B/host/test_core" 2>&1)"
tally q15 "$("$B/host/test_q15" 2>&1)"
# 1b. the bounded, seeded fuzz of the command parser (same sanitizers)
tally fuzz "$("$B/host/fuzz_parser" "${FUZZ_LINES:-1000000}" "${FUZZ_SEED:-1}" 2>&1)"

# 2. the golden headers in tests/golden are what labkit exports today (drift check)
if $PY -c "import labkit.export" 2>/dev/null; then
    rm -rf "$B/golden-now"
    if $PY tests/make_golden.py "$B/golden-now" >/dev/null 2>&1 &&
       diff -r -x '*.json' tests/golden "$B/golden-now" >/dev/null 2>&1; then
        echo "[golden] tests/golden matches a fresh labkit export"; total_p=$((total_p + 1))
    else
        echo "[golden] FAIL tests/golden differs from a fresh 'python -m labkit export' (run: make -C firmware golden)"
        total_f=$((total_f + 1))
    fi
else
    echo "[golden] FAIL labkit.export is not importable with $PY"; total_f=$((total_f + 1))
fi

# 3. the sketch folder holds the current core (the Arduino IDE compiles those copies)
ok=1
for f in core/*.c core/*.h; do cmp -s "$f" "arduino/labkit_fw/$(basename "$f")" || ok=0; done
if [ $ok = 1 ]; then echo "[sync] arduino/labkit_fw has the current core"; total_p=$((total_p + 1));
else echo "[sync] FAIL arduino/labkit_fw is out of date (run: make -C firmware sync)"; total_f=$((total_f + 1)); fi

# 4. the ELF fits the ATmega328P
if [ -n "$LK_HAVE_AVR" ]; then
avr-size -C --mcu=atmega328p "$B/avr/labkit_fw.elf" | sed 's/^/[size] /'
avr-size -C --mcu=atmega328p "$B/avr-core/labkit_fw.elf" | grep -E 'Program|Data' | sed 's/^/[size arduino-core build] /'
prog=$(avr-size -A "$B/avr/labkit_fw.elf" | awk '$1==".text"||$1==".data"{s+=$2} END{print s}')
ram=$(avr-size -A "$B/avr/labkit_fw.elf" | awk '$1==".data"||$1==".bss"||$1==".noinit"{s+=$2} END{print s}')
if [ "$prog" -le 32256 ] && [ "$ram" -le 1792 ]; then
    echo "[size] flash $prog of 32256 bytes (0.5 KB bootloader kept), RAM $ram of 2048 (>= 256 left for the stack)"; total_p=$((total_p + 1))
else
    echo "[size] FAIL flash $prog / RAM $ram do not fit"; total_f=$((total_f + 1))
fi
fi

# 5. F28335 control path on the host (stub TI headers), with the default header and with a
#    header exported for 20 kHz (the timer follows LK_RATE_HZ)
tally f28335 "$("$B/f28335/test_f28335" 2>&1)"
tally f28335-rate "$("$B/f28335/test_f28335_rate" 2>&1)"

# 5b. a header exported for another rate than the board's stops the build, naming both
rate_refused() { # $1 = name, $2.. = compiler command; the build must fail with the #error
    name=$1; shift
    out=$("$@" 2>&1)
    if [ $? -ne 0 ] && printf '%s' "$out" | grep -q '#error' &&
       printf '%s' "$out" | grep -q '20000 Hz' && printf '%s' "$out" | grep -q '1000 Hz'; then
        echo "[rate] $name: a 20 kHz header on a 1 kHz board stops the build (#error, both rates named)"
        total_p=$((total_p + 1))
    else
        echo "[rate] FAIL $name: a 20 kHz header on a 1 kHz board did not stop the build:"
        printf '%s\n' "$out" | tail -n 5
        total_f=$((total_f + 1))
    fi
}
rate_refused f28335 ${CC:-cc} -std=c99 -DLK_F28335_HOST -DLK_PARAMS_FILE="\"$PWD/tests/golden/rst_sk.h\"" \
    -If28335/host -If28335 -Icore -fsyntax-only f28335/lk_f28335.c
[ -z "$LK_HAVE_AVR" ] || rate_refused avr avr-g++ -mmcu=atmega328p -DF_CPU=16000000UL -DLK_PARAMS_FILE="\"$PWD/tests/golden/rst_sk.h\"" \
    -x c++ -Iarduino/labkit_fw -fsyntax-only arduino/labkit_fw/labkit_fw.ino

if [ -n "$LK_HAVE_AVR" ] && [ -n "$LK_HAVE_SIMAVR" ]; then
# 6. the real AVR ELF in simavr: handshake, stream, watchdog, faults, cycles, stack margin
tally simavr "$(timeout 240 "$B/sim/lk_sim" "$B/avr/labkit_fw.elf" test --stack-end "$(cat "$B/avr/stack_end.txt")" 2>&1)"

# 7. the same sketch linked with Debian's arduino-core-avr (as the Arduino IDE builds it)
[ -z "$LK_HAVE_ACORE" ] || tally simavr-arduino-core "$(timeout 240 "$B/sim/lk_sim" "$B/avr-core/labkit_fw.elf" test --stream-seconds 3 2>&1)"

# 8. the fast link: the 2 kHz, 500000 baud build streams 10 s without losing a frame
tally simavr-2khz "$(timeout 240 "$B/sim/lk_sim" "$B/fast2k/avr/labkit_fw.elf" stream --rate 2000 --baud 500000 --stream-seconds 10 2>&1)"

# 9. the fixed-point path: the Q15 PI (export --fixed-point) at 2 kHz, 500000 baud, streams 10 s
tally simavr-q15 "$(timeout 240 "$B/sim/lk_sim" "$B/q15-2k/avr/labkit_fw.elf" stream --rate 2000 --baud 500000 --stream-seconds 10 --tag q15 2>&1)"

fi

[ -z "$skipped" ] || echo "[skip] skipped: $skipped (the host tests, the fuzz, the golden, sync and f28335 checks ran)"
echo "$total_p passed, $total_f failed"
[ "$total_f" = 0 ]
