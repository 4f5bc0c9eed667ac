# Tests: doctest unit tests (engine and module formulas), an example out-of-tree plugin, and
# regression/physics tests that run the sabo executable and check its outputs with Python.
find_program(SABO_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT SABO_PYTHON)
  find_program(SABO_PYTHON NAMES python3 REQUIRED)
endif()

# Example plugin (a module built outside the tree's registry) and one with a wrong ABI version.
add_library(sabo_example_plugin MODULE plugin/example_plugin.cpp)
target_link_libraries(sabo_example_plugin PRIVATE sabo_engine)
add_library(sabo_bad_abi_plugin MODULE plugin/example_plugin.cpp)
target_link_libraries(sabo_bad_abi_plugin PRIVATE sabo_engine)
target_compile_definitions(sabo_bad_abi_plugin PRIVATE SABO_EXAMPLE_WRONG_ABI=1)
# A module that injects a NaN (tests/regression/test_unstable.py).
add_library(sabo_fault_plugin MODULE plugin/fault_plugin.cpp)
target_link_libraries(sabo_fault_plugin PRIVATE sabo_engine)

file(GLOB unit_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(sabo_unit ${unit_sources})
target_link_libraries(sabo_unit PRIVATE sabo_modules sabo_engine doctest::doctest)
target_compile_definitions(sabo_unit PRIVATE
  SABO_TEST_PLUGIN="$<TARGET_FILE:sabo_example_plugin>"
  SABO_TEST_BAD_PLUGIN="$<TARGET_FILE:sabo_bad_abi_plugin>")
add_dependencies(sabo_unit sabo_example_plugin sabo_bad_abi_plugin sabo_fault_plugin)
add_test(NAME unit COMMAND sabo_unit)

set(REG ${CMAKE_CURRENT_SOURCE_DIR}/regression)
set(SABO_TEST_ENV "SABO=$<TARGET_FILE:sabo>;SABO_ROOT=${PROJECT_SOURCE_DIR};SABO_TEST_OUT=${CMAKE_CURRENT_BINARY_DIR}/out;SABO_PLUGIN=$<TARGET_FILE:sabo_example_plugin>;SABO_FAULT_PLUGIN=$<TARGET_FILE:sabo_fault_plugin>")
foreach(t bad_input key_ranges mesh_import readers overlap plugin_cli trace interrupt restart crash_safety unstable fuzz determinism mass_conservation still_tank poiseuille
    blocks_dem blocks_fluid bonds sweep pier valley column_collapse valley_alpha pier_sweep level_probe)
  add_test(NAME ${t} COMMAND ${SABO_PYTHON} ${REG}/test_${t}.py)
  set_tests_properties(${t} PROPERTIES ENVIRONMENT "${SABO_TEST_ENV}" TIMEOUT 900)
endforeach()
# With a sanitizer build beside this one (scripts/test.sh builds build-sanitize/): its unit
# tests, and the fuzz test throws its cases at its sabo (a sanitizer report fails the test).
set(SABO_SANITIZED_DIR "" CACHE PATH "A build with SABO_SANITIZE=ON whose tests ctest runs too")
set(SABO_SANITIZER_ENV "ASAN_OPTIONS=detect_leaks=1:abort_on_error=0;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
if(SABO_SANITIZED_DIR)
  add_test(NAME unit_sanitized COMMAND ${SABO_SANITIZED_DIR}/tests/sabo_unit)
  set_tests_properties(unit_sanitized PROPERTIES ENVIRONMENT "${SABO_SANITIZER_ENV}" LABELS sanitize)
  set_property(TEST fuzz APPEND PROPERTY ENVIRONMENT "SABO_FUZZ=${SABO_SANITIZED_DIR}/sabo;${SABO_SANITIZER_ENV}")
endif()
# With a portable build beside this one (scripts/test.sh builds build-portable/): the same case
# in both gives the same bits (arch_compare).
set(SABO_PORTABLE_DIR "" CACHE PATH "A build with SABO_ARCH=portable whose sabo ctest compares with this one")
if(SABO_PORTABLE_DIR)
  add_test(NAME arch_compare COMMAND ${SABO_PYTHON} ${REG}/test_arch_compare.py)
  set_tests_properties(arch_compare PROPERTIES
    ENVIRONMENT "${SABO_TEST_ENV};SABO_PORTABLE=${SABO_PORTABLE_DIR}/sabo" TIMEOUT 900)
endif()
# Runs too long for CI's 20 minutes (README, "Tests and benchmark"): ctest -L long.
set_tests_properties(valley_alpha pier_sweep PROPERTIES LABELS long TIMEOUT 3600)
