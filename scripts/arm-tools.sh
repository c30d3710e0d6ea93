# Sourced by scripts/firmware.sh and scripts/m0.sh: step headings, a command check, and the tools
# both need (qemu-system-arm, arm-none-eabi-size and a Rust target), installed with apt-get when
# they are missing and the script runs as root.

: "${ECOMPASS_T0:=$(date +%s)}"; export ECOMPASS_T0
step() { printf '\n==> [%4ss] %s\n' "$(($(date +%s) - ECOMPASS_T0))" "$*"; }
have() { command -v "$1" >/dev/null 2>&1; }

# arm_tools TARGET: installs what is missing, adds the Rust target, prints the tool versions.
arm_tools() {
    step "tools: qemu-system-arm, arm-none-eabi-size, the $1 target"
    if ! have qemu-system-arm || ! have arm-none-eabi-size; then
        if [ "$(id -u)" = 0 ] && have apt-get; then
            apt-get update -qq
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq qemu-system-arm binutils-arm-none-eabi >/dev/null
        else
            echo "qemu-system-arm and arm-none-eabi-size are needed:" >&2
            echo "  apt-get install qemu-system-arm binutils-arm-none-eabi" >&2
            exit 1
        fi
    fi
    rustup target add "$1" >/dev/null
    qemu-system-arm --version | head -n 1
    arm-none-eabi-size --version | head -n 1
}
