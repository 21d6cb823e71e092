# find_package(atitude CONFIG) for a build of this repository: the imported
# target atitude::atitude is the static library of crates/ffi
# (target/release/libatitude_ffi.a, made by `cargo build --release -p
# atitude-ffi`) with the generated header crates/ffi/include/atitude.h.
# From a project outside the repository: -Datitude_DIR=<repo>/crates/ffi/cmake.
get_filename_component(_atitude_root "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
set(_atitude_lib "${_atitude_root}/target/release/libatitude_ffi.a")
if(NOT EXISTS "${_atitude_lib}")
  set(atitude_FOUND FALSE)
  set(atitude_NOT_FOUND_MESSAGE
      "${_atitude_lib} is missing: build it with `cargo build --release -p atitude-ffi` in ${_atitude_root}")
  return()
endif()
include(CMakeFindDependencyMacro)
find_dependency(Threads)
if(NOT TARGET atitude::atitude)
  add_library(atitude::atitude STATIC IMPORTED)
  set_target_properties(atitude::atitude PROPERTIES
    IMPORTED_LOCATION "${_atitude_lib}"
    INTERFACE_INCLUDE_DIRECTORIES "${_atitude_root}/crates/ffi/include"
    INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS};m;rt")
endif()
set(atitude_VERSION 0.1.0)
