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
# a build folder configured for another checkout (a moved or copied
# repository) is made again. Without CMake or a compiler the C programs are
# not built, and the tests that need them say SKIPPED (fail with CI=true).
cmake_build() { # SOURCE BUILD [CMAKE ARGS...]
  local src=$1 build=$2
  shift 2
  if ! command -v cmake >/dev/null 2>&1; then
    echo "not built: $build (cmake is missing; launch/setup.sh installs it)"
    return 0
  fi
  if [ -f "$build/CMakeCache.txt" ] && ! grep -qxF "CMAKE_HOME_DIRECTORY:INTERNAL=$(pwd -P)/$src" "$build/CMakeCache.txt"; then
    rm -rf "$build"
  fi
  if ! { cmake -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null && cmake --build "$build"; }; then
    echo "not built: $build (the CMake build failed, above)"
  fi
}
cmake_build examples/c-estimator target/c-estimator
cmake_build examples/c-plant target/c-plant
cmake_build examples/cpp-controller target/cpp-controller
cmake_build examples/cpp-monitor target/cpp-monitor
cmake_build tests/c target/c-tests
# the same with AddressSanitizer and UndefinedBehaviorSanitizer
cmake_build tests/c target/c-asan -DATITUDE_SANITIZE=ON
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
