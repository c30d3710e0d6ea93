#!/usr/bin/env bash
# The core on a Cortex-M0+ class target (thumbv6m-none-eabi: ARMv6-M, no FPU, no atomic
# read-modify-write): the firmware crate firmware/qemu-m4f, unchanged, built for that target.
#   1. builds the QEMU test and the size probes (size-base, size-heading, size-heading-runtime,
#      and size-fit with the `fit` feature: the streaming Calibrator, then the heading) for
#      thumbv6m-none-eabi; the stack top is put at the end of the micro:bit's 16 KiB of RAM (the
#      crate's memory.x is the 4 MiB of mps2-an386). The calibration is built, not run: its
#      `finish` needs about 39 KB of stack on the M4F, more than the micro:bit has;
#   2. runs the QEMU test on `-machine microbit` (nRF51, a Cortex-M0 CPU model: an instruction
#      outside ARMv6-M faults): every embedded reading must match the host's f32 result bit for bit;
#   3. counts the instructions of one heading call on the micro:bit: each size probe runs with one
#      instruction per translation block and `-d exec,nochain` (one log line per executed
#      instruction); size-heading minus size-base is the core's heading call;
#   4. runs the same test ELF on mps2-an386 for its per-call figures (SysTick at 25 MHz under
#      `-icount shift=0`, 40 instructions per tick, as in scripts/firmware.sh): the instructions an
#      ELF executes do not depend on the CPU model that executes it (the probes count the same on
#      both machines), whereas the micro:bit's SysTick runs at 16 MHz, which the firmware's
#      tick constant does not know, so its cost lines are not printed from the micro:bit run;
#   5. prints .text/.rodata/.data/.bss and flash of every build (arm-none-eabi-size -A).
# Installs qemu-system-arm and binutils-arm-none-eabi with apt-get when they are missing and it
# runs as root. Set QEMU_TIMEOUT (seconds, default 120) to change the per-run timeout.
set -euo pipefail
cd "$(dirname "$0")/.."

FW=firmware/qemu-m4f
TARGET=thumbv6m-none-eabi
TIMEOUT="${QEMU_TIMEOUT:-120}"
ELF="$FW/target/elf-m0"
# nRF51822 (micro:bit v1): 256 KiB of flash at 0, 16 KiB of RAM at 0x20000000.
FLASH_MAX=$((256 * 1024))
STACK_TOP=0x20004000

# shellcheck source=scripts/arm-tools.sh
source scripts/arm-tools.sh
arm_tools "$TARGET"

# One instruction per translation block: `-singlestep` until QEMU 8.1 renamed it.
if qemu-system-arm -accel tcg,help 2>&1 | grep -q one-insn-per-tb; then
    ONE_INSN=(-accel tcg,one-insn-per-tb=on)
else
    ONE_INSN=(-singlestep)
fi

# Builds the named binaries of the firmware crate for $TARGET (with the features in $FEATURES)
# and copies the ELFs to $ELF/<name><suffix>.elf. The crate's own target dir, so the builds share
# dependencies; another triple than scripts/firmware.sh's, so its builds are not disturbed.
build() {
    local suffix="$1"
    shift
    local args=() bin
    for bin in "$@"; do
        args+=(--bin "$bin")
    done
    (cd "$FW" && cargo build -q --release --locked --target-dir target --target "$TARGET" \
        --config "target.$TARGET.rustflags = [\"-C\", \"link-arg=-Tlink.x\", \"-C\", \"link-arg=--defsym=_stack_start=$STACK_TOP\"]" \
        ${FEATURES:+--features "$FEATURES"} "${args[@]}")
    mkdir -p "$ELF"
    for bin in "$@"; do
        cp "$FW/target/$TARGET/release/$bin" "$ELF/$bin$suffix.elf"
    done
}

qemu() {
    local machine="$1"
    shift
    local status=0
    timeout "$TIMEOUT" qemu-system-arm -machine "$machine" -nographic -monitor none \
        -semihosting-config enable=on,target=native "$@" || status=$?
    if [ "$status" = 124 ]; then
        echo "timeout after ${TIMEOUT}s on $machine" >&2
    fi
    return "$status"
}

section() { arm-none-eabi-size -A "$1" | awk -v s="$2" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'; }
flash() {
    local elf="$ELF/$1.elf"
    echo $(($(section "$elf" .vector_table) + $(section "$elf" .text) + $(section "$elf" .rodata) + $(section "$elf" .data)))
}

step "build for $TARGET: the test and the heading probes; size-fit (--features fit)"
rm -rf "$ELF"
FEATURES="" build "" qemu-m4f size-base size-heading size-heading-runtime
FEATURES=fit build "-fit" size-fit
for name in qemu-m4f size-base size-heading size-heading-runtime; do
    if [ "$(flash "$name")" -gt "$FLASH_MAX" ]; then
        echo "$name does not fit the micro:bit's 256 KiB of flash" >&2
        exit 1
    fi
done

step "QEMU test on -machine microbit (Cortex-M0): heading only"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
qemu microbit -icount shift=0 -kernel "$ELF/qemu-m4f.elf" >"$log" || status=$?
grep -v '^cost ' "$log"
if [ "$status" != 0 ] || ! grep -qx 'qemu-m4f: PASS' "$log"; then
    echo "the thumbv6m test failed on the micro:bit (status $status)" >&2
    exit 1
fi

step "instructions of one heading call on -machine microbit (one log line per instruction)"
count() {
    local trace
    trace=$(mktemp)
    qemu microbit "${ONE_INSN[@]}" -d exec,nochain -D "$trace" -kernel "$ELF/$1.elf" ||
        { rm -f "$trace"; echo "$1 failed on the micro:bit" >&2; return 1; }
    grep -c '^Trace' "$trace"
    rm -f "$trace"
}
base=$(count size-base)
heading=$(count size-heading)
runtime=$(count size-heading-runtime)
echo "size-base: $base instructions from reset to exit"
echo "size-heading - size-base (attitude_from_counts, constant calibration): $((heading - base)) instructions"
echo "size-heading-runtime - size-base (Compass::new + with_axes + attitude_from_counts): $((runtime - base)) instructions"

step "per-call figures: the same test ELF on mps2-an386 (-icount shift=0, SysTick at 25 MHz)"
status=0
qemu mps2-an386 -cpu cortex-m4 -icount shift=0 -kernel "$ELF/qemu-m4f.elf" >"$log" || status=$?
if [ "$status" != 0 ] || ! grep -qx 'qemu-m4f: PASS' "$log"; then
    cat "$log"
    echo "the thumbv6m test failed on mps2-an386 (status $status)" >&2
    exit 1
fi
grep '^cost ' "$log"

step "sizes for $TARGET (bytes; arm-none-eabi-size -A; flash = .vector_table + .text + .rodata + .data)"
printf '%-28s %8s %8s %8s %8s %8s\n' build .text .rodata .data .bss flash
for name in qemu-m4f size-base size-heading size-heading-runtime size-fit-fit; do
    elf="$ELF/$name.elf"
    [ -f "$elf" ] || continue
    printf '%-28s %8d %8d %8d %8d %8d\n' "$name" "$(section "$elf" .text)" "$(section "$elf" .rodata)" \
        "$(section "$elf" .data)" "$(section "$elf" .bss)" "$(flash "$name")"
done
base=$(flash size-base)
echo
echo "core heading path, constant calibration (size-heading - size-base): $(($(flash size-heading) - base)) bytes of flash"
echo "core heading path, run-time calibration (size-heading-runtime - size-base): $(($(flash size-heading-runtime) - base)) bytes of flash"
echo "core heading path + streaming calibrator (size-fit - size-base): $(($(flash size-fit-fit) - base)) bytes of flash"
