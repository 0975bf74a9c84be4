cmake_minimum_required(VERSION 3.25)
project(ossify VERSION 0.1.0 LANGUAGES C CXX)

# Release unless the caller chose: the encoder's inner loops are 20x slower at -O0.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(OSSIFY_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(OSSIFY_BUILD_TESTS "Build the GoogleTest suite" ON)
option(OSSIFY_BUILD_BENCH "Build the benchmarks" ON)
option(OSSIFY_BUILD_FUZZ "Build the libFuzzer targets (clang only; see scripts/fuzz.sh)" OFF)

include(GNUInstallDirs)
include(cmake/OssifyWarnings.cmake)

if(OSSIFY_BUILD_FUZZ)
  # Coverage instrumentation for everything; the fuzz target itself links the libFuzzer driver.
  # Undefined behaviour aborts, so that the fuzzer reports it instead of printing and going on.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(OSSIFY_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)
find_package(meshoptimizer REQUIRED)

add_subdirectory(formats)
add_subdirectory(encoder)
add_subdirectory(runtime)
add_subdirectory(tools)

if(OSSIFY_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(OSSIFY_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(OSSIFY_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# Package config: find_package(ossify) gives ossify::rig, ossify::io, ossify::encoder, ossify::runtime.
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/ossifyConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/ossifyConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ossify)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/ossifyConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(EXPORT ossifyTargets NAMESPACE ossify:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ossify)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ossifyConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/ossifyConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ossify)
