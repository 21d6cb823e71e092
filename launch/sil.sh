#!/usr/bin/env bash
# The nominal closed loop, software in the loop: builds atitude in release
# mode and runs SCENARIO (default launch/nominal.toml) as seven processes over
# iceoryx2 shared memory. The run folder is runs/<scenario name> unless
# --out is given; extra arguments go to `atitude run`.
#
#   launch/sil.sh                                  # nominal, 1500 s
#   launch/sil.sh launch/law-a.toml --seed 7       # any scenario, any option
set -euo pipefail
cd "$(dirname "$0")/.."
scenario="launch/nominal.toml"
if [[ $# -gt 0 && "$1" != -* ]]; then
  scenario="$1"
  shift
fi
# the same build as launch/test.sh's, so either reuses the other's target/;
# cargo shows each crate as it compiles it
if [ ! -x target/release/atitude ]; then
  echo "building atitude in release mode: the first build compiles about 300 crates and takes 6 to 10 minutes on 2 cores; later builds reuse target/" >&2
fi
cargo build --release --workspace --bins
exec target/release/atitude run "$scenario" "$@"
