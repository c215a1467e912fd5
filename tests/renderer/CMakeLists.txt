# GoogleTest suites of the renderer: one executable per test_*.cpp, every test
# registered with CTest so `ctest -j` spreads them over the cores.
include(GoogleTest)

add_library(snell_test_support STATIC support.cpp)
target_link_libraries(snell_test_support PUBLIC snell_renderer_internal GTest::gtest)
target_compile_definitions(snell_test_support PUBLIC
  SNELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SNELL_CLI="$<TARGET_FILE:snell>")

file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${test_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE snell_test_support GTest::gtest_main)
  add_dependencies(${name} snell)
  gtest_discover_tests(${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    DISCOVERY_TIMEOUT 30
    PROPERTIES TIMEOUT 600 LABELS renderer)
endforeach()

# The PNG test decodes the CLI's output with libpng, independently of OpenImageIO, which writes it.
find_package(PNG REQUIRED)
target_link_libraries(test_validation PRIVATE PNG::PNG)
