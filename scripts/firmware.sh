#!/usr/bin/env bash
# Firmware proof on an emulated Cortex-M4F (QEMU mps2-an386, firmware/qemu-m4f):
#   1. checks that the embedded calibration is what `ecompass-cli export --format rust` writes;
#   2. builds the firmware (heading only, and heading + fits when the `fit` feature exists) and
#      the size probes for thumbv7em-none-eabihf;
#   3. runs the QEMU test (exit status non-zero on any mismatch, panic, fault or timeout);
#   4. prints the cost figures: instructions per call (from the QEMU run, `-icount shift=0` +
#      SysTick) and .text/.rodata/.data/.bss of every build (arm-none-eabi-size), and a summary
#      of the streaming calibrator (fit::session::Calibrator<f32, N>, fed one sample at a time):
#      flash of heading + calibrator (size-fit - size-base), its state (size_of), the stack high
#      water of push and of finish, instructions per push (median, max) and for finish.
# Installs qemu-system-arm and binutils-arm-none-eabi with apt-get when they are missing and it
# runs as root. Set QEMU_TIMEOUT (seconds, default 120) to change the per-run timeout.
set -euo pipefail
cd "$(dirname "$0")/.."

FW=firmware/qemu-m4f
TARGET=thumbv7em-none-eabihf
TIMEOUT="${QEMU_TIMEOUT:-120}"

# shellcheck source=scripts/arm-tools.sh
source scripts/arm-tools.sh
arm_tools "$TARGET"

step "embedded calibration = ecompass-cli export -c $FW/data/calibration.json --format rust"
cargo run -q -p ecompass-cli -- export -c "$FW/data/calibration.json" --format rust |
    diff -u "$FW/src/generated/calibration.rs" - ||
    { echo "$FW/src/generated/calibration.rs is stale (see tests/tests/firmware_data.rs)" >&2; exit 1; }
echo "identical"

# Builds every binary of the firmware crate with the given features and copies the ELFs to
# $FW/target/elf/<name><suffix>.elf (one target dir, so the builds share dependencies).
build() {
    local suffix="$1"
    shift
    (cd "$FW" && cargo build -q --release --locked --target-dir target --bins "$@")
    mkdir -p "$FW/target/elf"
    local bin
    for bin in qemu-m4f size-base size-heading size-heading-runtime size-fit; do
        local elf="$FW/target/$TARGET/release/$bin"
        [ -f "$elf" ] && cp "$elf" "$FW/target/elf/$bin$suffix.elf"
    done
    return 0
}

run_qemu() {
    local status=0
    timeout "$TIMEOUT" qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
        -monitor none -semihosting-config enable=on,target=native -icount shift=0 \
        -kernel "$1" || status=$?
    if [ "$status" = 124 ]; then
        echo "timeout after ${TIMEOUT}s: $1" >&2
    fi
    return "$status"
}

has_fit=false
if grep -q '^fit = ' "$FW/Cargo.toml" && [ -f "$FW/src/fit.rs" ]; then
    has_fit=true
fi

step "cargo fmt --check (the firmware crate is its own workspace)"
(cd "$FW" && cargo fmt --check)

step "build: heading only (default features)"
rm -rf "$FW/target/elf"
build ""
if $has_fit; then
    step "build: heading + fits (--features fit)"
    build "-fit" --features fit
fi

step "QEMU test: heading only"
run_qemu "$FW/target/elf/qemu-m4f.elf"
fit_log=$(mktemp)
trap 'rm -f "$fit_log"' EXIT
if $has_fit; then
    step "QEMU test: heading + on-device calibration"
    # pipefail: a failing run fails the pipeline, and set -e the script.
    run_qemu "$FW/target/elf/qemu-m4f-fit.elf" | tee "$fit_log"
fi

step "sizes (bytes; arm-none-eabi-size -A; flash = .vector_table + .text + .rodata + .data)"
section() { arm-none-eabi-size -A "$1" | awk -v s="$2" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'; }
printf '%-28s %8s %8s %8s %8s %8s\n' build .text .rodata .data .bss flash
row() {
    local elf="$FW/target/elf/$1.elf"
    [ -f "$elf" ] || return 0
    local v t r d b
    v=$(section "$elf" .vector_table)
    t=$(section "$elf" .text)
    r=$(section "$elf" .rodata)
    d=$(section "$elf" .data)
    b=$(section "$elf" .bss)
    printf '%-28s %8d %8d %8d %8d %8d\n' "$1" "$t" "$r" "$d" "$b" $((v + t + r + d))
}
for name in qemu-m4f qemu-m4f-fit size-base size-heading size-heading-runtime size-fit-fit; do
    row "$name"
done
flash() {
    local elf="$FW/target/elf/$1.elf"
    echo $(($(section "$elf" .text) + $(section "$elf" .rodata) + $(section "$elf" .data)))
}
base=$(flash size-base)
echo
echo "core heading path, constant calibration (size-heading - size-base): $(($(flash size-heading) - base)) bytes of flash"
echo "core heading path, run-time calibration (size-heading-runtime - size-base): $(($(flash size-heading-runtime) - base)) bytes of flash"
if [ -f "$FW/target/elf/size-fit-fit.elf" ]; then
    echo "core heading path + streaming calibrator (size-fit - size-base): $(($(flash size-fit-fit) - base)) bytes of flash"
fi
if [ -s "$fit_log" ]; then
    echo
    echo "streaming calibrator (Cortex-M4F, from the QEMU run above):"
    grep '^calibrator ' "$fit_log" | sed 's/^/  /'
fi
