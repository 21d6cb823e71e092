#!/usr/bin/env bash
# Everything the tests need, then the tests (release build, shared with
# launch/sil.sh so the build is reused).
set -euo pipefail
cd "$(dirname "$0")/.."
bash launch/setup.sh
# the example components (examples/) are programs the tests start
cargo build --release --workspace --bins
cargo test --release --workspace "$@"
