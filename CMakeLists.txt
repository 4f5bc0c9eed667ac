# sabo: debris-flow / sabo-dam simulation engine (WCSPH + HBP + rigid DEM blocks + bonds).
# Top-level build: dependencies, the engine library, the modules, the sabo executable, tests, bench.
cmake_minimum_required(VERSION 3.25)
project(sabo VERSION 0.1.0 LANGUAGES C CXX)  # C is needed by FindHDF5's try_compile

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
include(GNUInstallDirs)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SABO_WERROR "Treat warnings as errors (on in CI)" OFF)
option(SABO_BUILD_TESTS "Build the test suite" ON)
option(SABO_BUILD_BENCH "Build the benchmark" ON)
# Instruction set: x86-64-v3 (AVX2 + FMA, every x86 server since about 2015) by default; the
# pair loops have AVX2 paths and a portable fallback. "native" tunes for the build machine,
# "portable" leaves the compiler's default (x86-64 baseline, SSE2). A build machine that cannot
# run AVX2 code falls back to portable with a message, so the tests never die of SIGILL.
set(SABO_ARCH "x86-64-v3" CACHE STRING "Target instruction set: x86-64-v3, native or portable")
set_property(CACHE SABO_ARCH PROPERTY STRINGS x86-64-v3 native portable)

# The checked build (CI builds one beside the release build, -DSABO_CHECKED=ON): every access a
# node body makes to a field, a global or a shared structure is held to the node's declarations,
# and one that goes around its context during a step throws (engine/core/checked.hpp); with
# AddressSanitizer + UndefinedBehaviorSanitizer at -O1 with line tables. Without UBSan's vptr
# check: oneTBB's flow graph recycles its task objects in memory of its own (libtbb is not
# instrumented), which that check reports as a downcast to an invalid vptr.
option(SABO_CHECKED "Checked build: declared-access checks, -fsanitize=address,undefined" OFF)
if(SABO_CHECKED)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr
                      -fno-sanitize-recover=undefined -fno-omit-frame-pointer -O1 -g1
                      -Wno-maybe-uninitialized)
  add_link_options(-fsanitize=address,undefined)
  # SABO_SANITIZED: tests/unit/neighbor_points.hpp thins its brute-force reference.
  add_compile_definitions(SABO_CHECKED SABO_SANITIZED)
endif()
# A ThreadSanitizer build (CI runs the determinism case in one): needs a oneTBB built with
# ThreadSanitizer too (scripts/tsan_tbb.sh builds Debian's source package so; point TBB_DIR at
# it), or TSan cannot see the library's synchronisation and reports its task hand-offs.
option(SABO_TSAN "Build with -fsanitize=thread" OFF)
if(SABO_TSAN)
  if(SABO_CHECKED)
    message(FATAL_ERROR "SABO_TSAN and SABO_CHECKED are separate builds (TSan and ASan exclude each other)")
  endif()
  add_compile_options(-fsanitize=thread -O1 -g1 -Wno-maybe-uninitialized -Wno-tsan)
  add_link_options(-fsanitize=thread)
endif()

add_compile_options(-Wall -Wextra -Wpedantic -Wno-unknown-pragmas -Wno-missing-field-initializers)
if(SABO_WERROR)
  add_compile_options(-Werror)
endif()
# No contraction of a*b + c into fma behind the code's back: the SIMD and scalar forms of a pair
# formula (the fluid's force node and the blocks' coupling node) must round the same way, so the
# pair forces stay exactly opposite whatever the compiler inlines or vectorises. Explicit fma is
# still used where a loop wants it. sqrt without errno and arithmetic that never traps (sabo
# enables no floating-point exceptions) let the pair loops vectorise their selects.
add_compile_options(-ffp-contract=off -fno-math-errno -fno-trapping-math)
if(NOT SABO_ARCH STREQUAL "portable")
  include(CheckCXXSourceRuns)
  set(CMAKE_REQUIRED_FLAGS "-march=${SABO_ARCH}")
  check_cxx_source_runs("
    #include <immintrin.h>
    int main() {
      volatile float a = 2.0f;
      __m256 v = _mm256_fmadd_ps(_mm256_set1_ps(a), _mm256_set1_ps(a), _mm256_set1_ps(a));
      return _mm256_movemask_ps(_mm256_cmp_ps(v, _mm256_set1_ps(6.0f), _CMP_EQ_OQ)) == 0xff ? 0 : 1;
    }" SABO_ARCH_RUNS_${SABO_ARCH})
  unset(CMAKE_REQUIRED_FLAGS)
  if(SABO_ARCH_RUNS_${SABO_ARCH})
    add_compile_options(-march=${SABO_ARCH})
    set(SABO_ARCH_BUILT ${SABO_ARCH})
  else()
    message(WARNING "this machine cannot run -march=${SABO_ARCH} code (no AVX2/FMA): building the "
                    "portable fallback (SABO_ARCH=portable)")
  endif()
endif()

if(NOT SABO_ARCH_BUILT)
  set(SABO_ARCH_BUILT portable)
endif()
# The source's commit (when built from a git checkout; at configure time), in run.json's build
# and in checkpoints: a checkpoint is read only by the build that wrote it.
set(SABO_SOURCE_ID "unknown")
find_package(Git QUIET)
if(GIT_FOUND AND EXISTS ${CMAKE_SOURCE_DIR}/.git)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
                  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE SABO_SOURCE_ID
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(NOT SABO_SOURCE_ID)
    set(SABO_SOURCE_ID "unknown")
  endif()
endif()

find_package(TBB REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
# HDF5 from its static archive where it links: Debian's libhdf5_serial.so needs libcurl, and with
# it OpenSSL, GnuTLS, Kerberos, LDAP and some thirty more libraries (for its S3 driver, which sabo
# never uses), 6 MB of resident memory in every sabo process before it reads a case. The archive
# is not position-independent, so it cannot go into libsabo_engine.so: the engine leaves HDF5's
# symbols undefined and every executable that links the engine links the archive after it
# (engine/CMakeLists.txt), so the library binds to the executable's copy. Off, or where the
# archive does not link, the shared library as before.
option(SABO_HDF5_STATIC "Link HDF5's static archive into the executables" ON)
set(SABO_HDF5_ARCHIVE "")
if(SABO_HDF5_STATIC)
  set(_h5_dirs "")
  foreach(l ${HDF5_C_LIBRARIES})
    get_filename_component(d "${l}" DIRECTORY)
    list(APPEND _h5_dirs "${d}")
  endforeach()
  find_library(SABO_HDF5_A NAMES libhdf5.a libhdf5_serial.a PATHS ${_h5_dirs} NO_DEFAULT_PATH)
  find_library(SABO_SZ_LIB NAMES sz)
  find_library(SABO_Z_LIB NAMES z)
  if(SABO_HDF5_A AND SABO_SZ_LIB AND SABO_Z_LIB)
    include(CheckCSourceCompiles)
    set(CMAKE_REQUIRED_INCLUDES ${HDF5_INCLUDE_DIRS})
    set(CMAKE_REQUIRED_LIBRARIES ${SABO_HDF5_A} ${SABO_SZ_LIB} ${SABO_Z_LIB} m ${CMAKE_DL_LIBS})
    check_c_source_compiles("
      #include <hdf5.h>
      int main(void) {
        hid_t f = H5Fcreate(\"x.h5\", H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
        return H5Fclose(f) < 0;
      }" SABO_HDF5_ARCHIVE_LINKS)
    unset(CMAKE_REQUIRED_INCLUDES)
    unset(CMAKE_REQUIRED_LIBRARIES)
    if(SABO_HDF5_ARCHIVE_LINKS)
      set(SABO_HDF5_ARCHIVE ${SABO_HDF5_A} ${SABO_SZ_LIB} ${SABO_Z_LIB} m ${CMAKE_DL_LIBS})
    endif()
  endif()
  if(NOT SABO_HDF5_ARCHIVE)
    message(STATUS "sabo: HDF5's static archive not found or does not link: the shared library")
  endif()
endif()
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

add_subdirectory(engine)
add_subdirectory(modules)

# scripts/plot.py compiled into sabo (sabo run --plots writes it to the output folder and runs it).
file(READ ${CMAKE_SOURCE_DIR}/scripts/plot.py SABO_PLOT_PY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/scripts/plot.py)
configure_file(engine/app/plot_script.cpp.in ${CMAKE_BINARY_DIR}/plot_script.cpp @ONLY)
add_executable(sabo engine/app/main.cpp engine/app/sweep.cpp engine/app/process.cpp engine/app/slurm.cpp
                    ${CMAKE_BINARY_DIR}/plot_script.cpp)
target_link_libraries(sabo PRIVATE sabo_modules sabo_engine CLI11::CLI11 nlohmann_json::nlohmann_json)

# Install (cmake --install build --prefix P): bin/sabo, lib/libsabo_engine.so, the engine's
# headers in include/sabo and a CMake package, so that out-of-tree modules build the way
# examples/module_template does: find_package(sabo) gives sabo::engine and sabo_PLUGIN_ABI.
include(CMakePackageConfigHelpers)
set_target_properties(sabo PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
install(TARGETS sabo RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set_target_properties(sabo_engine PROPERTIES EXPORT_NAME engine)
install(TARGETS sabo_engine EXPORT saboTargets LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY engine/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/sabo
        FILES_MATCHING PATTERN "*.hpp" PATTERN "app" EXCLUDE)
install(EXPORT saboTargets NAMESPACE sabo:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sabo)
# The plugin ABI version a plugin must return from sabo_plugin_abi() (module/module.hpp).
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/engine/module/module.hpp)
file(STRINGS engine/module/module.hpp _abi REGEX "constexpr int kPluginAbi = [0-9]+")
string(REGEX MATCH "kPluginAbi = ([0-9]+)" _abi "${_abi}")
set(SABO_PLUGIN_ABI "${CMAKE_MATCH_1}")
configure_package_config_file(cmake/saboConfig.cmake.in
  ${CMAKE_BINARY_DIR}/saboConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sabo
  PATH_VARS CMAKE_INSTALL_BINDIR)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/saboConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/saboConfig.cmake ${CMAKE_BINARY_DIR}/saboConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sabo)

if(SABO_BUILD_TESTS)
  find_package(doctest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SABO_BUILD_BENCH)
  add_subdirectory(bench)
endif()
