#!/usr/bin/env bash
# Everything the tests need, then the tests (release build, shared with
# launch/sil.sh so the build is reused).
set -euo pipefail
cd "$(dirname "$0")/.."
bash launch/setup.sh
cargo test --release --workspace "$@"
