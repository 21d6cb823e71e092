#!/usr/bin/env bash
# Everything the project needs beyond the Rust toolchain. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
rustup component add rustfmt clippy >/dev/null 2>&1 || true
