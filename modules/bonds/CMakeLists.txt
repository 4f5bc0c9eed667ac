sabo_module(NAME bonds SOURCES bonds.cpp)
