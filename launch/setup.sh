#!/usr/bin/env bash
# Everything the project needs beyond the Rust toolchain. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
rustup component add rustfmt clippy >/dev/null 2>&1 || true
# the report's plots need a TrueType font
if [ ! -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] && [ -z "${ATITUDE_FONT:-}" ] && command -v apt-get >/dev/null 2>&1; then
  apt-get update -qq && apt-get install -y -qq fonts-dejavu-core >/dev/null
fi
# C and C++ compilers and CMake, for the C library's examples and tests
# (examples/c-estimator, tests/c; docs/c-api.md)
if { ! command -v cmake >/dev/null 2>&1 || ! command -v gcc >/dev/null 2>&1 || ! command -v g++ >/dev/null 2>&1; } && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  apt-get update -qq && apt-get install -y -qq cmake gcc g++ make >/dev/null
fi
# GNU parallel, for the sharded campaign of launch/campaign-parallel.sh
# (tests/campaign.rs runs it)
if ! command -v parallel >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  apt-get update -qq && apt-get install -y -qq parallel >/dev/null
fi
# Python: a venv with the iceoryx2 package of the same version as the Rust
# crate, for the Python example component (examples/python/requirements.txt),
# and the independent readers the tests use (tests/python/requirements.txt).
# Installed again whenever either list changes.
py=target/pyenv/bin/python
stamp=target/pyenv/.requirements.sha256
want=$(cat examples/python/requirements.txt tests/python/requirements.txt | sha256sum | cut -d' ' -f1)
if [ ! -x "$py" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  if [ ! -x "$py" ] && ! python3 -m venv target/pyenv >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1; then
      apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
    fi
    python3 -m venv target/pyenv
  fi
  "$py" -m pip install -q --disable-pip-version-check \
    -r examples/python/requirements.txt -r tests/python/requirements.txt
  echo "$want" >"$stamp"
fi
# Node: the readers and clients Foxglove and Lichtblick are built on
# (tests/node/package.json: @mcap/core's stream reader, @foxglove/ws-protocol's
# client), for tests/telemetry.rs. Node and npm from the Debian packages;
# installed again whenever the lock file changes.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq nodejs npm >/dev/null
  fi
fi
nstamp=tests/node/node_modules/.package-lock.sha256
nwant=$(sha256sum tests/node/package-lock.json | cut -d' ' -f1)
if [ "$(cat "$nstamp" 2>/dev/null)" != "$nwant" ]; then
  (cd tests/node && npm ci --no-audit --no-fund --loglevel=error)
  echo "$nwant" >"$nstamp"
fi
