# sabo: debris-flow / sabo-dam simulation engine (WCSPH + HBP + rigid DEM blocks + bonds).
# Top-level build: dependencies, the engine library, the modules, the sabo executable, tests, bench.
cmake_minimum_required(VERSION 3.25)
project(sabo VERSION 0.1.0 LANGUAGES C CXX)  # C is needed by FindHDF5's try_compile

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SABO_WERROR "Treat warnings as errors (on in CI)" OFF)
option(SABO_BUILD_TESTS "Build the test suite" ON)
option(SABO_BUILD_BENCH "Build the benchmark" ON)
option(SABO_NATIVE "Optimise for the build machine (-march=native)" OFF)

add_compile_options(-Wall -Wextra -Wpedantic -Wno-unknown-pragmas -Wno-missing-field-initializers)
if(SABO_WERROR)
  add_compile_options(-Werror)
endif()
if(SABO_NATIVE)
  add_compile_options(-march=native)
endif()

find_package(TBB REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)

add_subdirectory(engine)
add_subdirectory(modules)

# scripts/plot.py compiled into sabo (sabo run --plots writes it to the output folder and runs it).
file(READ ${CMAKE_SOURCE_DIR}/scripts/plot.py SABO_PLOT_PY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/scripts/plot.py)
configure_file(engine/app/plot_script.cpp.in ${CMAKE_BINARY_DIR}/plot_script.cpp @ONLY)
add_executable(sabo engine/app/main.cpp engine/app/sweep.cpp engine/app/process.cpp
                    ${CMAKE_BINARY_DIR}/plot_script.cpp)
target_link_libraries(sabo PRIVATE sabo_modules sabo_engine CLI11::CLI11)

if(SABO_BUILD_TESTS)
  find_package(doctest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SABO_BUILD_BENCH)
  add_subdirectory(bench)
endif()
