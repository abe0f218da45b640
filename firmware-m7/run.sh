#!/usr/bin/env bash
# Records a canned episode with x86 firmware-sim (mcu profile, synthetic world: no MuJoCo),
# builds the Cortex-M7 image around it and boots it under QEMU (mps2-an500). Exits non-zero
# unless every replayed command equals the recorded x86 one. Then prints flash and RAM use.
#   bash firmware-m7/run.sh        (needs qemu-system-arm and the thumbv7em-none-eabihf target)
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-$PWD/target}"
canned="$target/canned-m7.bin"
cargo run -q -p ltm-firmware-sim -- --profile mcu --world synthetic --seed 7 --max-ticks 40 --camera-every 2 \
  --record-canned "$canned" | grep "canned recording"
cd firmware-m7
LTM_CANNED="$canned" cargo run -q --release
elf="$target/thumbv7em-none-eabihf/release/ltm-firmware-m7"
[ -f "$elf" ] || elf="target/thumbv7em-none-eabihf/release/ltm-firmware-m7"
# flash = vector table + code + read-only data (the recording included) + initialised data;
# static RAM = .data + .bss (the stack takes the rest of the 1 MB)
size -A "$elf" | awk -v canned="$(stat -c %s "$canned")" '
  $1==".vector_table"||$1==".text"||$1==".rodata" {flash+=$2}
  $1==".data" {flash+=$2; ram+=$2}
  $1==".bss"||$1==".uninit" {ram+=$2}
  END {
    printf "flash %d B of 2,097,152 (recording %d B, code and constants %d B); static RAM %d B of 1,048,576\n", flash, canned, flash-canned, ram
    if (flash > 2097152 || ram > 1048576) { print "over the STM32H7-class budget"; exit 1 }
  }'
