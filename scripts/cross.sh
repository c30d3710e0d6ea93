#!/usr/bin/env bash
# Raspberry Pi builds of ecompass-cli, run under qemu-user.
#
#   Pi 3/4/5, 64-bit Pi OS  aarch64-unknown-linux-musl       rust-lld, static musl     qemu-aarch64 -cpu cortex-a53
#   Pi 2/3/4/5, 32-bit OS   armv7-unknown-linux-gnueabihf    arm-linux-gnueabihf-gcc,  qemu-arm -cpu cortex-a7
#                                                            static glibc
#   Pi Zero/1 (ARMv6)       arm-unknown-linux-gnueabi        arm-linux-gnueabi-gcc,    qemu-arm -cpu arm1176
#                                                            static glibc (soft-float)
#
# Every binary is static, so it runs on any Pi OS release and under qemu-user without a
# sysroot. The ARMv6 build is soft-float: Debian has no ARMv6 hard-float C library (its armhf
# is ARMv7), while its armel glibc is ARMv5TE code, which the ARM1176 runs; a static
# soft-float binary runs on the hard-float Raspberry Pi OS. When rustup cannot download the
# target's standard library, it is built from the rust-src component (-Zbuild-std, allowed on
# the pinned stable toolchain with RUSTC_BOOTSTRAP=1, for that one build only).
#
# Each binary runs, emulated: `calibrate --simulate`, then the offline round trip `fit` on the
# samples it saved and `heading` with the refitted calibration. The host build of the CLI runs
# the same simulation and redoes the fit and headings from the emulated files; the results
# must agree (samples and calibrations to 1e-12 relative, headings to 0.001°, the printed
# resolution; measured: identical on all three), and the ARMv7
# binary must fail on the ARM1176 (proof that the ARMv6 check can fail).
#
# Debug-style builds (profile `pi`: no debug info, opt-level 0 except the numeric crates at 1)
# keep the CI cost small; CROSS_PROFILE=release builds what you would copy to a Pi and prints
# its sizes. Installs qemu-user and the two ARM cross compilers with apt-get when they are
# missing and it runs as root. CROSS_TARGETS selects targets (default: all three).
set -euo pipefail
cd "$(dirname "$0")/.."

: "${ECOMPASS_T0:=$(date +%s)}"; export ECOMPASS_T0
step() { printf '\n==> [%4ss] %s\n' "$(($(date +%s) - ECOMPASS_T0))" "$*"; }
have() { command -v "$1" >/dev/null 2>&1; }

PROFILE="${CROSS_PROFILE:-pi}"
TARGETS="${CROSS_TARGETS:-aarch64-unknown-linux-musl armv7-unknown-linux-gnueabihf arm-unknown-linux-gnueabi}"
RUNS=target/pi-runs

# The CI profile: cheap to build, fast enough to run emulated (the fits live in the core).
PROFILE_ARGS=()
if [ "$PROFILE" = pi ]; then
    PROFILE_ARGS=(
        --config 'profile.pi.inherits="dev"'
        --config 'profile.pi.debug=false'
        --config 'profile.pi.incremental=false'
        --config 'profile.pi.opt-level=0'
        --config 'profile.pi.package."*".opt-level=0'
        --config 'profile.pi.package.ecompass-core.opt-level=1'
        --config 'profile.pi.package.ecompass-sim.opt-level=1'
        --config 'profile.pi.package.nalgebra.opt-level=1'
    )
fi

# target → qemu program, CPU, linker
qemu_of() { case "$1" in aarch64-*) echo qemu-aarch64 ;; *) echo qemu-arm ;; esac; }
cpu_of() {
    case "$1" in
        aarch64-*) echo cortex-a53 ;;
        armv7-*) echo cortex-a7 ;;
        arm-*) echo arm1176 ;;
    esac
}
linker_of() {
    case "$1" in
        *-musl) echo rust-lld ;;
        *-gnueabihf) echo arm-linux-gnueabihf-gcc ;;
        *-gnueabi) echo arm-linux-gnueabi-gcc ;;
    esac
}

step "tools: qemu-user, ARM cross linkers, Rust targets"
need=()
have qemu-aarch64 && have qemu-arm || need+=(qemu-user)
case "$TARGETS" in *gnueabihf*) have arm-linux-gnueabihf-gcc || need+=(gcc-arm-linux-gnueabihf libc6-dev-armhf-cross) ;; esac
case "$TARGETS" in *gnueabi\ * | *gnueabi) have arm-linux-gnueabi-gcc || need+=(gcc-arm-linux-gnueabi libc6-dev-armel-cross) ;; esac
if [ "${#need[@]}" -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && have apt-get; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
    else
        echo "needed: apt-get install ${need[*]}" >&2
        exit 1
    fi
fi
qemu-arm --version | head -n 1
declare -A BUILD_STD
for t in $TARGETS; do
    if rustup target add "$t" >/dev/null 2>&1; then
        BUILD_STD[$t]=no
    else
        echo "rustup has no standard library for $t here: building it from rust-src"
        rustup component add rust-src >/dev/null
        BUILD_STD[$t]=yes
    fi
done

step "host reference: debug build, calibrate --simulate"
cargo build -q -p ecompass-cli
HOST="$PWD/target/debug/ecompass-cli"
rm -rf "$RUNS"
mkdir -p "$RUNS/host"
(cd "$RUNS/host" && "$HOST" calibrate --simulate -o cal.json >calibrate.txt)
grep -E "verdict|after calibration" "$RUNS/host/calibrate.txt"

# numdiff A B WHAT TOL: compares the numbers of A and B line by line (relative difference,
# numbers below 1 compared absolutely); the "created" date line is skipped. Prints the largest.
numdiff() {
    awk -v what="$3" -v tol="$4" '
        function nums(line, arr,   n, s) {
            n = 0; s = line
            while (match(s, /-?[0-9]+(\.[0-9]+)?([eE][-+]?[0-9]+)?/)) {
                arr[++n] = substr(s, RSTART, RLENGTH) + 0; s = substr(s, RSTART + RLENGTH)
            }
            return n
        }
        FNR == NR { a[FNR] = $0; na_lines = FNR; next }
        /"created"/ { lines++; next }
        {
            lines++
            na = nums(a[FNR], x); nb = nums($0, y)
            if (na != nb) { print "  " what ": line " FNR " differs: " a[FNR] " | " $0; bad = 1; next }
            for (i = 1; i <= na; i++) {
                d = x[i] - y[i]; if (d < 0) d = -d
                m = (x[i] < 0 ? -x[i] : x[i]); if (m < 1) m = 1
                if (d / m > worst) worst = d / m
            }
        }
        END {
            if (lines == 0 || lines != na_lines) { print "  " what ": " na_lines " lines against " lines; bad = 1 }
            printf "  %s: %d lines, largest relative difference %.3g (limit %g)\n", what, lines, worst, tol
            exit bad || worst > tol
        }
    ' "$1" "$2"
}

# headdiff A B: heading CSVs, column by column in degrees (heading wraps at 360), same status.
headdiff() {
    awk -F, '
        FNR == NR { a[FNR] = $0; na_lines = FNR; next }
        FNR == 1 { next }
        {
            split(a[FNR], x, ","); rows++
            if (x[NF] != $NF) { print "  status differs on row " FNR ": " a[FNR] " | " $0; bad = 1 }
            for (i = 1; i < NF; i++) {
                d = x[i] - $i; if (d < 0) d = -d
                if (d > 180) d = 360 - d
                if (d > worst) worst = d
            }
        }
        END {
            if (rows == 0 || rows + 1 != na_lines) { print "  headings: " na_lines " lines against " rows + 1; bad = 1 }
            printf "  headings: %d rows, largest difference %.4g° (limit 0.001°)\n", rows, worst
            exit bad || worst > 0.001
        }
    ' "$1" "$2"
}

# The emulated runs of one target (in the background while the next target builds).
run_target() {
    local t="$1" bin="$2" dir="$RUNS/$1"
    local q
    q="$(qemu_of "$t") -cpu $(cpu_of "$t")"
    rm -rf "$dir" && mkdir -p "$dir"
    (
        cd "$dir"
        $q "$bin" --version
        $q "$bin" calibrate --simulate -o cal.json >calibrate.txt
        grep -E "verdict|after calibration" calibrate.txt
        $q "$bin" fit --accel cal-samples.csv --mag cal-samples.csv -o refit.json >fit.txt
        $q "$bin" heading -c refit.json --input cal-samples.csv >headings.csv
        "$HOST" fit --accel cal-samples.csv --mag cal-samples.csv -o host-refit.json >/dev/null 2>&1
        "$HOST" heading -c refit.json --input cal-samples.csv >host-headings.csv
    ) || return 1
    local host="$RUNS/host"
    numdiff "$dir/cal-samples.csv" "$host/cal-samples.csv" "simulated samples = host's" 1e-12 &&
        numdiff "$dir/cal.json" "$host/cal.json" "calibrate --simulate = host's" 1e-12 &&
        numdiff "$dir/refit.json" "$dir/host-refit.json" "fit = host's fit of the same file" 1e-12 &&
        headdiff "$dir/headings.csv" "$dir/host-headings.csv"
}

declare -A PIDS
for t in $TARGETS; do
    step "build $t ($PROFILE)"
    start=$SECONDS
    env_linker="CARGO_TARGET_$(echo "$t" | tr 'a-z-' 'A-Z_')_LINKER"
    env_flags="CARGO_TARGET_$(echo "$t" | tr 'a-z-' 'A-Z_')_RUSTFLAGS"
    vars=("$env_linker=$(linker_of "$t")" "$env_flags=-C target-feature=+crt-static")
    std=()
    if [ "${BUILD_STD[$t]}" = yes ]; then
        vars+=(RUSTC_BOOTSTRAP=1)
        std=(-Zbuild-std=std,panic_abort) # panic_abort for the release profile
    fi
    env "${vars[@]}" cargo build -q -p ecompass-cli --target "$t" --profile "$PROFILE" \
        "${std[@]}" "${PROFILE_ARGS[@]}"
    bin="$PWD/target/$t/$PROFILE/ecompass-cli"
    file "$bin" 2>/dev/null | cut -d, -f1-2 || true
    echo "built in $((SECONDS - start)) s"
    run_target "$t" "$bin" >"$RUNS/$t.log" 2>&1 &
    PIDS[$t]=$!
done

step "emulated runs: calibrate --simulate, fit, heading (compared with the host)"
failed=0
for t in $TARGETS; do
    status=0
    wait "${PIDS[$t]}" || status=$?
    echo "--- $t under $(qemu_of "$t") -cpu $(cpu_of "$t"): $([ $status = 0 ] && echo ok || echo "FAILED ($status)")"
    cat "$RUNS/$t.log"
    [ "$status" = 0 ] || failed=1
done

case "$TARGETS" in
    *armv7-unknown-linux-gnueabihf*arm-unknown-linux-gnueabi* | *arm-unknown-linux-gnueabi*armv7-unknown-linux-gnueabihf*)
        step "the ARMv7 binary must not run on the ARM1176 (the ARMv6 check can fail)"
        status=0
        qemu-arm -cpu arm1176 "target/armv7-unknown-linux-gnueabihf/$PROFILE/ecompass-cli" --version >/dev/null 2>&1 || status=$?
        if [ "$status" = 132 ]; then
            echo "SIGILL, as expected"
        else
            echo "expected SIGILL (132), got $status" >&2
            failed=1
        fi
        ;;
esac

step "sizes (bytes; $PROFILE profile)"
for t in $TARGETS; do
    printf '%-34s %10d\n' "$t" "$(stat -c %s "target/$t/$PROFILE/ecompass-cli")"
done
exit "$failed"
