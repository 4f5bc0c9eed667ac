# The benchmark: runs a case for a fixed number of steps at each thread count and reports
# particle-steps per second, in total and per node (JSON and a table).
# Each thread count runs in a child process of the bench (so memory figures are its own), with
# the CLI's process helpers.
add_executable(sabo_bench bench.cpp ${PROJECT_SOURCE_DIR}/engine/app/process.cpp
                          ${CMAKE_BINARY_DIR}/plot_script.cpp)
target_link_libraries(sabo_bench PRIVATE sabo_modules sabo_engine CLI11::CLI11)
