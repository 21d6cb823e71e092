#!/usr/bin/env bash
# Everything the project needs beyond the Rust toolchain. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
rustup component add rustfmt clippy >/dev/null 2>&1 || true
# the report's plots need a TrueType font
if [ ! -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] && [ -z "${ATITUDE_FONT:-}" ] && command -v apt-get >/dev/null 2>&1; then
  apt-get update -qq && apt-get install -y -qq fonts-dejavu-core >/dev/null
fi
# the Python example component: a venv with the iceoryx2 package of the
# same version as the Rust crate (examples/python/requirements.txt)
py=target/pyenv/bin/python
if ! "$py" -c 'import iceoryx2, sys; sys.exit(0 if iceoryx2.__name__ else 1)' >/dev/null 2>&1; then
  if ! python3 -m venv target/pyenv >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1; then
      apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
    fi
    python3 -m venv target/pyenv
  fi
  "$py" -m pip install -q --disable-pip-version-check -r examples/python/requirements.txt
fi
