cmake_minimum_required(VERSION 3.20)
project(granpack VERSION 0.3.3 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(GRANPACK_NATIVE "Tune for the build machine (-march=native); results stay bitwise reproducible only on the same CPU" OFF)
option(GRANPACK_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GRANPACK_BUILD_BENCH "Build the Google Benchmark kernels" ON)
option(GRANPACK_NO_AVX512_CLONES "Compile the vectorised contact kernels for SSE2 and AVX2 only (to measure the AVX2 code on an AVX-512 CPU)" OFF)

add_compile_options(-Wall -Wextra -Wpedantic)
# No fused multiply-add contraction: the force kernels are compiled for several instruction
# sets (engine/src/contact_kernels.cpp) and must give the same bits on each.
add_compile_options(-ffp-contract=off)
# errno from sqrt/exp is never read; without it the compiler may vectorise math in the force loops.
# No -ffast-math: NaN and infinity detection is part of the stability governor.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG -fno-math-errno")
if(GRANPACK_NATIVE)
  add_compile_options(-march=native)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenMP REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib>=0.11)

# --- engine: pure computation, JSON in and out, no HTTP/SQL
file(GLOB GRANPACK_ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/engine/src/*.cpp)
add_library(granpack_engine STATIC ${GRANPACK_ENGINE_SOURCES})
# The vector clones gather neighbour positions; GCC's generic tuning would emulate each
# gather with scalar loads.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  # GCC 12's AVX-512 headers start some intrinsics from an undefined register, which
  # -Wmaybe-uninitialized reports inside the header (a false positive).
  # -fno-trapping-math lets GCC evaluate both sides of the contact law's selects (the Mindlin
  # slip branch) as vector code; without masked instructions (AVX2, SSE2) it otherwise keeps
  # those loops scalar. It changes no result: nothing here reads the floating-point flags.
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/engine/src/contact_kernels.cpp PROPERTIES
    COMPILE_OPTIONS "-mtune-ctrl=use_gather_4parts,use_gather;-Wno-maybe-uninitialized;-fno-trapping-math")
endif()
if(GRANPACK_NO_AVX512_CLONES)
  set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/engine/src/contact_kernels.cpp APPEND PROPERTY
    COMPILE_DEFINITIONS GRANPACK_NO_AVX512_CLONES)
endif()
target_include_directories(granpack_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/engine/include)
target_link_libraries(granpack_engine PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
target_compile_definitions(granpack_engine PUBLIC GRANPACK_VERSION="${PROJECT_VERSION}"
  GRANPACK_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

# --- service: store (SQLite), queue, worker pool, HTTP API
file(GLOB GRANPACK_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*.cpp)
if(GRANPACK_SERVER_SOURCES)
  add_library(granpack_server STATIC ${GRANPACK_SERVER_SOURCES})
  target_include_directories(granpack_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/server)
  target_link_libraries(granpack_server PUBLIC granpack_engine SQLite::SQLite3 PkgConfig::HTTPLIB
    spdlog::spdlog Threads::Threads)
  target_compile_definitions(granpack_server PUBLIC GRANPACK_SCHEMA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/schema")
endif()

# --- client: the `granpack` command
file(GLOB GRANPACK_CLIENT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/client/*.cpp)
add_executable(granpack ${GRANPACK_CLIENT_SOURCES})
target_include_directories(granpack PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/client)
target_link_libraries(granpack PRIVATE granpack_engine spdlog::spdlog Threads::Threads)
if(TARGET granpack_server)
  target_link_libraries(granpack PRIVATE granpack_server)
endif()

if(GRANPACK_BUILD_TESTS)
  # The contact kernels alone, without their AVX-512 clone (avx2) and without any clone
  # (sse2), for tests/: their bit-for-bit tests then also run, on a CPU with AVX-512, the code
  # that CPUs without it run. Defined here, where the kernel file's compile options apply.
  foreach(variant avx2 sse2)
    add_library(granpack_kernels_${variant} STATIC ${CMAKE_CURRENT_SOURCE_DIR}/engine/src/contact_kernels.cpp
                ${CMAKE_CURRENT_SOURCE_DIR}/engine/src/bulk_memory.cpp)
    target_include_directories(granpack_kernels_${variant} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/engine/include)
    target_link_libraries(granpack_kernels_${variant} PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
  endforeach()
  target_compile_definitions(granpack_kernels_avx2 PRIVATE GRANPACK_NO_AVX512_CLONES)
  target_compile_definitions(granpack_kernels_sse2 PRIVATE GRANPACK_NO_VECTOR_CLONES)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GRANPACK_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
    add_subdirectory(bench)
  endif()
endif()
