sabo_module(NAME bonds SOURCES bonds.cpp bond_output.cpp)
