# GoogleTest suites of the worker's own classes (caches, heartbeat, stop logic),
# one executable per test_*.cpp; the worker with real coordinators is tested
# from tests/service.
include(GoogleTest)

file(GLOB worker_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${worker_test_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(worker_${name} ${source})
  target_link_libraries(worker_${name} PRIVATE snell_worker_lib GTest::gtest_main)
  target_compile_definitions(worker_${name} PRIVATE SNELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(worker_${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    DISCOVERY_TIMEOUT 30
    PROPERTIES TIMEOUT 120 LABELS worker)
endforeach()
