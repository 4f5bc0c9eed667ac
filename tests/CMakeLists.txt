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
# A module whose node accesses what it did not declare (tests/regression/test_checked.py runs
# it in the checked build).
add_library(sabo_access_fault_plugin MODULE plugin/access_fault_plugin.cpp)
target_link_libraries(sabo_access_fault_plugin PRIVATE sabo_engine)

file(GLOB unit_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(sabo_unit ${unit_sources})
target_link_libraries(sabo_unit PRIVATE sabo_modules sabo_engine doctest::doctest)
target_compile_definitions(sabo_unit PRIVATE
  SABO_TEST_PLUGIN="$<TARGET_FILE:sabo_example_plugin>"
  SABO_TEST_BAD_PLUGIN="$<TARGET_FILE:sabo_bad_abi_plugin>")
add_dependencies(sabo_unit sabo_example_plugin sabo_bad_abi_plugin sabo_fault_plugin
  sabo_access_fault_plugin)
add_test(NAME unit COMMAND sabo_unit)

set(REG ${CMAKE_CURRENT_SOURCE_DIR}/regression)
set(SABO_TEST_ENV "SABO=$<TARGET_FILE:sabo>;SABO_ROOT=${PROJECT_SOURCE_DIR};SABO_TEST_OUT=${CMAKE_CURRENT_BINARY_DIR}/out;SABO_PLUGIN=$<TARGET_FILE:sabo_example_plugin>;SABO_FAULT_PLUGIN=$<TARGET_FILE:sabo_fault_plugin>")
foreach(t bad_input key_ranges mesh_import readers overlap plugin_cli trace interrupt restart crash_safety unstable fuzz determinism mass_conservation still_tank poiseuille
    blocks_dem blocks_fluid bonds sweep slurm pier valley column_collapse valley_alpha pier_sweep level_probe
    mdbc mdbc_known mdbc_fine neighbor_list)
  add_test(NAME ${t} COMMAND ${SABO_PYTHON} ${REG}/test_${t}.py)
  set_tests_properties(${t} PROPERTIES ENVIRONMENT "${SABO_TEST_ENV}" TIMEOUT 900)
endforeach()
# cmake --install of this build into a temporary prefix, and examples/module_template built
# against that prefix alone and run as a plugin of the installed sabo.
add_test(NAME install COMMAND ${SABO_PYTHON} ${REG}/test_install.py)
set_tests_properties(install PROPERTIES TIMEOUT 900 ENVIRONMENT
  "${SABO_TEST_ENV};SABO_BUILD_DIR=${CMAKE_BINARY_DIR};SABO_CMAKE=${CMAKE_COMMAND};SABO_CTEST=${CMAKE_CTEST_COMMAND}")
# With a checked build beside this one (scripts/test.sh builds build-checked/, SABO_CHECKED=ON:
# declared-access checks, ASan + UBSan): its unit tests; every built-in case a few dozen steps
# in its sabo, and its access-fault plugin stopped (checked); the fuzz test throws its cases at
# its sabo (a sanitizer report fails the test).
set(SABO_CHECKED_DIR "" CACHE PATH "A build with SABO_CHECKED=ON whose tests ctest runs too")
set(SABO_SANITIZER_ENV "ASAN_OPTIONS=detect_leaks=1:abort_on_error=0;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
if(SABO_CHECKED_DIR)
  add_test(NAME unit_checked COMMAND ${SABO_CHECKED_DIR}/tests/sabo_unit)
  set_tests_properties(unit_checked PROPERTIES ENVIRONMENT "${SABO_SANITIZER_ENV}" LABELS checked)
  add_test(NAME checked COMMAND ${SABO_PYTHON} ${REG}/test_checked.py)
  set_tests_properties(checked PROPERTIES LABELS checked TIMEOUT 1200 ENVIRONMENT
    "${SABO_TEST_ENV};${SABO_SANITIZER_ENV};SABO_CHECKED_BIN=${SABO_CHECKED_DIR}/sabo;SABO_ACCESS_FAULT_PLUGIN=${SABO_CHECKED_DIR}/tests/libsabo_access_fault_plugin.so")
  set_property(TEST fuzz APPEND PROPERTY ENVIRONMENT "SABO_FUZZ=${SABO_CHECKED_DIR}/sabo;${SABO_SANITIZER_ENV}")
endif()
# With a ThreadSanitizer build beside this one (scripts/test.sh builds build-tsan/ against a
# oneTBB built with TSan): the determinism case on the graph executor, 2 and 4 threads (tsan).
set(SABO_TSAN_DIR "" CACHE PATH "A build with SABO_TSAN=ON whose sabo ctest runs the determinism case in")
if(SABO_TSAN_DIR)
  add_test(NAME tsan COMMAND ${SABO_PYTHON} ${REG}/test_tsan.py)
  set_tests_properties(tsan PROPERTIES LABELS checked TIMEOUT 1200 ENVIRONMENT
    "${SABO_TEST_ENV};SABO_TSAN_BIN=${SABO_TSAN_DIR}/sabo")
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
set_tests_properties(valley_alpha pier_sweep mdbc_fine PROPERTIES LABELS long TIMEOUT 3600)
# What an issue asks and the code does not yet do, with its figures (ctest -L known_failure -V).
set_tests_properties(mdbc_known PROPERTIES LABELS known_failure)
