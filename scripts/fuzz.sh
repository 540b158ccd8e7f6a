#!/usr/bin/env bash
# Fuzzes the bridge's command decoding and the AIS decoder, each for a fixed budget
# (not part of the tests).
#   scripts/fuzz.sh [SECONDS]   (default 300 each)
# Installs cargo-fuzz from crates.io if missing. Uses a nightly toolchain when there is
# one (AddressSanitizer); on stable it fuzzes without a sanitizer (Rust's own checks).
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
budget="${1:-300}"
command -v cargo-fuzz >/dev/null || cargo install --locked cargo-fuzz
if rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
    toolchain=(+nightly)
    sanitizer=address
else
    toolchain=()
    sanitizer=none
fi
mkdir -p corpus/bridge_commands corpus/ais_decoder
cargo "${toolchain[@]}" fuzz run --sanitizer "$sanitizer" bridge_commands corpus/bridge_commands -- \
    -max_total_time="$budget" -max_len=4200 -print_final_stats=1
# Seeded with the test feeds: real sentences for the fuzzer to mutate.
cp ../tests/data/ais/*.nmea corpus/ais_decoder/
cargo "${toolchain[@]}" fuzz run --sanitizer "$sanitizer" ais_decoder corpus/ais_decoder -- \
    -max_total_time="$budget" -max_len=4096 -print_final_stats=1
