# A role of your own in C++: cmake -S examples/cpp-monitor -B target/cpp-monitor && cmake --build target/cpp-monitor
# (after `cargo build --release -p atitude-ffi`; launch/test.sh does both).
cmake_minimum_required(VERSION 3.16)
project(atitude_cpp_monitor CXX)
find_package(atitude 0.1 CONFIG REQUIRED HINTS "${CMAKE_CURRENT_LIST_DIR}/../../crates/ffi/cmake")
add_executable(atitude-cpp-monitor monitor.cpp)
set_target_properties(atitude-cpp-monitor PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
target_compile_options(atitude-cpp-monitor PRIVATE -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra -pedantic -Werror)
target_link_libraries(atitude-cpp-monitor PRIVATE atitude::atitude)
