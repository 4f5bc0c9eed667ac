sabo_module(NAME blocks SOURCES blocks.cpp)
