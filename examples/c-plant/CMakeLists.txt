# The C plant: cmake -S examples/c-plant -B target/c-plant && cmake --build target/c-plant
# (after `cargo build --release -p atitude-ffi`; launch/test.sh does both).
cmake_minimum_required(VERSION 3.16)
project(atitude_c_plant C)
find_package(atitude 0.1 CONFIG REQUIRED HINTS "${CMAKE_CURRENT_LIST_DIR}/../../crates/ffi/cmake")
add_executable(atitude-c-plant plant.c)
set_target_properties(atitude-c-plant PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
# the same IEEE operations as the Rust plant: no contraction into FMA, no fast-math
target_compile_options(atitude-c-plant PRIVATE -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra -pedantic -Werror)
target_link_libraries(atitude-c-plant PRIVATE atitude::atitude)
