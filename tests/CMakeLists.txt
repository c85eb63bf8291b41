find_package(GTest REQUIRED)
include(GoogleTest)

# One executable per test file, so a suite can be built and run on its own.
# Files named test_service_*.cpp link the service library as well.
file(GLOB GRANPACK_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${GRANPACK_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE granpack_engine GTest::gtest GTest::gtest_main)
  if(name MATCHES "^test_service_")
    target_link_libraries(${name} PRIVATE granpack_server)
  endif()
  target_compile_definitions(${name} PRIVATE
    GRANPACK_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
    GRANPACK_EXAMPLES_DIR="${CMAKE_SOURCE_DIR}/examples"
    GRANPACK_BINARY="$<TARGET_FILE:granpack>")
  add_dependencies(${name} granpack)
  # Runs go two at a time on small machines: threads that wait for each other should sleep,
  # not spin on a core the other test needs (results do not depend on it, only the time).
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 ENVIRONMENT OMP_WAIT_POLICY=passive)
endforeach()

# The kernel tests once more against the kernels without the AVX-512 clone and without any
# clone (CMakeLists.txt: granpack_kernels_avx2, _sse2): the AVX2 and SSE2 code checked bit for
# bit on any x86-64 CPU (the AVX2 one where the CPU has AVX2).
foreach(variant avx2 sse2)
  set(name test_contact_kernels_${variant})
  add_executable(${name} test_contact_kernels.cpp)
  target_link_libraries(${name} PRIVATE granpack_kernels_${variant} GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} TEST_PREFIX "${variant}:" DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT 900 ENVIRONMENT OMP_WAIT_POLICY=passive)
endforeach()

# The two-thread tests once more where OpenMP grants a single thread: the force pass then
# runs both halves, and the cohesion's whole scatter, on it, in order (no wait for a thread
# that is not there), with the same bits.
add_test(NAME one_thread_granted:TwoThreadTests
  COMMAND test_physics_validation --gtest_filter=Reproducibility.TwoThreadsGiveTheBitsOfOne:Reproducibility.ThreadCountMayChangeAtACheckpoint)
set_tests_properties(one_thread_granted:TwoThreadTests PROPERTIES TIMEOUT 900
  ENVIRONMENT "OMP_WAIT_POLICY=passive;OMP_THREAD_LIMIT=1")
