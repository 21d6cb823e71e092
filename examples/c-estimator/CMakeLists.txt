# The C estimator: cmake -S examples/c-estimator -B target/c-estimator && cmake --build target/c-estimator
# (after `cargo build --release -p atitude-ffi`; launch/test.sh does both).
cmake_minimum_required(VERSION 3.16)
project(atitude_c_estimator C)
find_package(atitude 0.1 CONFIG REQUIRED HINTS "${CMAKE_CURRENT_LIST_DIR}/../../crates/ffi/cmake")
add_executable(atitude-c-estimator estimator.c)
set_target_properties(atitude-c-estimator PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
# the same IEEE operations as the Rust filter: no contraction into FMA, no fast-math
target_compile_options(atitude-c-estimator PRIVATE -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra -pedantic -Werror)
target_link_libraries(atitude-c-estimator PRIVATE atitude::atitude)
