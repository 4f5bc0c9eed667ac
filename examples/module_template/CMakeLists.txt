# A sabo module built outside sabo's tree, against an installed sabo only:
#   cmake --install <sabo build> --prefix P
#   cmake -S examples/module_template -B build-template -DCMAKE_PREFIX_PATH=P
#   cmake --build build-template && ctest --test-dir build-template
#   P/bin/sabo --plugin build-template/libsabo_speed.so run CASE.toml \
#       --set 'case.modules=["sph", "boundary", "symplectic", "cfl", "speed"]' --set speed.scale=2
# Copy this folder to start a module of your own: rename the module, its node, field and keys.
cmake_minimum_required(VERSION 3.25)
project(sabo_module_template LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(sabo 0.1 REQUIRED)
message(STATUS "sabo ${sabo_VERSION} (plugin ABI ${sabo_PLUGIN_ABI}) at ${sabo_EXECUTABLE}")

# The module: a shared object that `sabo --plugin` loads.
add_library(sabo_speed MODULE speed_module.cpp)
target_link_libraries(sabo_speed PRIVATE sabo::engine)

# Its unit test: the kernel (speed_kernel.hpp) without a simulation.
find_package(doctest REQUIRED)
enable_testing()
add_executable(speed_test test_speed.cpp)
target_link_libraries(speed_test PRIVATE sabo::engine doctest::doctest)
add_test(NAME speed_test COMMAND speed_test)
