#!/usr/bin/env bash
# Everything the tests need, then the tests (release build, shared with
# launch/sil.sh so the build is reused). The output also goes to
# target/test.log; tests whose prerequisite is missing print one
# `SKIPPED: <test>: <why>` line (with CI=true they fail instead), and the
# count of those lines is printed at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
bash launch/setup.sh
# the example components (examples/) are programs the tests start
cargo build --release --workspace --bins
# the C library (crates/ffi: libatitude_ffi.a) and the C programs built on it
# with CMake: the C estimator and C++ controller examples, and the C programs
# of tests/ffi.rs
cargo build --release -p atitude-ffi
cmake -S examples/c-estimator -B target/c-estimator -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build target/c-estimator
cmake -S examples/cpp-controller -B target/cpp-controller -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build target/cpp-controller
cmake -S tests/c -B target/c-tests -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build target/c-tests
# the same with AddressSanitizer and UndefinedBehaviorSanitizer
cmake -S tests/c -B target/c-asan -DCMAKE_BUILD_TYPE=Release -DATITUDE_SANITIZE=ON >/dev/null
cmake --build target/c-asan
log=target/test.log
rc=0
cargo test --release --workspace "$@" 2>&1 | tee "$log" || rc=$?
skipped=$(grep -c '^SKIPPED: ' "$log" || true)
if [ "$skipped" -gt 0 ]; then
  echo
  echo "$skipped test(s) SKIPPED for a missing prerequisite (CI=true makes them fail):"
  grep '^SKIPPED: ' "$log" | sed 's/^/  /'
else
  echo "no test skipped"
fi
exit "$rc"
