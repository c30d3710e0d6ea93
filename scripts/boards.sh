#!/usr/bin/env bash
# Board examples (examples/*: micro:bit v2, STM32F3DISCOVERY), built for thumbv7em-none-eabihf,
# not run. Each example is its own cargo workspace with its own Cargo.lock (--locked); they
# share one target directory under target/boards so common crates build once.
#   1. each example's src/calibration.rs must be what `ecompass-cli export --format rust`
#      writes for its data/calibration.json;
#   2. cargo fmt --check, then a release build (what `cargo run --release` flashes);
#   3. the flash and RAM of each ELF (arm-none-eabi-size, when installed).
set -euo pipefail
cd "$(dirname "$0")/.."

: "${ECOMPASS_T0:=$(date +%s)}"; export ECOMPASS_T0
step() { printf '\n==> [%4ss] %s\n' "$(($(date +%s) - ECOMPASS_T0))" "$*"; }
TARGET=thumbv7em-none-eabihf
TARGET_DIR="$PWD/target/boards"
rustup target add "$TARGET" >/dev/null

for ex in examples/*/; do
    ex="${ex%/}"
    name="$(basename "$ex")"
    step "$name: calibration = ecompass-cli export -c $ex/data/calibration.json --format rust"
    cargo run -q -p ecompass-cli -- export -c "$ex/data/calibration.json" --format rust |
        diff -u "$ex/src/calibration.rs" - ||
        { echo "$ex/src/calibration.rs is stale: regenerate it with the command above" >&2; exit 1; }
    echo "identical"

    step "$name: cargo fmt --check, cargo build --release --locked ($TARGET)"
    start=$SECONDS
    (cd "$ex" && cargo fmt -- --check && cargo build -q --release --locked --target-dir "$TARGET_DIR")
    echo "built in $((SECONDS - start)) s"
done

step "sizes (bytes; flash = .vector_table + .text + .rodata + .data, RAM = .data + .bss + .uninit)"
if command -v arm-none-eabi-size >/dev/null 2>&1; then
    printf '%-32s %8s %8s\n' example flash RAM
    for ex in examples/*/; do
        name="$(basename "$ex")"
        elf="$TARGET_DIR/$TARGET/release/ecompass-$name"
        arm-none-eabi-size -A "$elf" | awk -v n="$name" '
            $1 ~ /^\.(vector_table|text|rodata)$/ { flash += $2 }
            $1 == ".data" { flash += $2; ram += $2 }
            $1 ~ /^\.(bss|uninit)$/ { ram += $2 }
            END { printf "%-32s %8d %8d\n", n, flash, ram }'
    done
else
    echo "arm-none-eabi-size not installed (scripts/firmware.sh installs it)"
fi
