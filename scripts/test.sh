#!/usr/bin/env bash
# The project's whole test suite, as run by CI (.ci/run). Installs what it needs.
set -euo pipefail
cd "$(dirname "$0")/.."

: "${ECOMPASS_T0:=$(date +%s)}"; export ECOMPASS_T0
step() { printf '\n==> [%4ss] %s\n' "$(($(date +%s) - ECOMPASS_T0))" "$*"; }

step "toolchain, thumbv7em-none-eabihf and thumbv6m-none-eabi targets"
rustup show active-toolchain
rustup component add rustfmt clippy >/dev/null 2>&1 || true
rustup target add thumbv7em-none-eabihf thumbv6m-none-eabi

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy -D warnings"
cargo clippy --workspace --all-targets --all-features -- -D warnings

step "no_std builds for thumbv7em-none-eabihf"
cargo build -p ecompass-core --target thumbv7em-none-eabihf
cargo build -p ecompass-core --target thumbv7em-none-eabihf --features serde
cargo build -p lsm303-driver --target thumbv7em-none-eabihf
cargo build -p lsm303-driver --target thumbv7em-none-eabihf --all-features

step "no_std builds for thumbv6m-none-eabi (Cortex-M0+: no FPU, no atomic read-modify-write)"
cargo build -p ecompass-core --target thumbv6m-none-eabi
cargo build -p ecompass-core --target thumbv6m-none-eabi --features serde
cargo build -p lsm303-driver --target thumbv6m-none-eabi
cargo build -p lsm303-driver --target thumbv6m-none-eabi --all-features

step "cargo doc (warnings denied)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --all-features

step "cargo test"
cargo test --workspace --all-features
scripts/firmware.sh # firmware on an emulated Cortex-M4F (QEMU mps2-an386): checks, costs
scripts/m0.sh       # the same firmware for thumbv6m-none-eabi on QEMU microbit (Cortex-M0): check, costs

step "published crates: cargo package (dry run: packaged sources build alone)"
cargo package -p ecompass-core -p lsm303-driver --allow-dirty
scripts/boards.sh # board examples (micro:bit v2, STM32F3DISCOVERY) built for thumbv7em
scripts/cross.sh  # Raspberry Pi builds of the CLI (aarch64, armv7, ARMv6) run under qemu-user
