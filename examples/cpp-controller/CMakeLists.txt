# The C++ controller: cmake -S examples/cpp-controller -B target/cpp-controller && cmake --build target/cpp-controller
# (after `cargo build --release -p atitude-ffi`; launch/test.sh does both).
cmake_minimum_required(VERSION 3.16)
project(atitude_cpp_controller CXX)
find_package(atitude 0.1 CONFIG REQUIRED HINTS "${CMAKE_CURRENT_LIST_DIR}/../../crates/ffi/cmake")
add_executable(atitude-cpp-controller controller.cpp)
set_target_properties(atitude-cpp-controller PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
# the same IEEE operations as the Rust law: no contraction into FMA, no fast-math
target_compile_options(atitude-cpp-controller PRIVATE -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra -pedantic -Werror)
target_link_libraries(atitude-cpp-controller PRIVATE atitude::atitude)
