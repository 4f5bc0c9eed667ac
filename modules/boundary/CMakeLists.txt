sabo_module(NAME boundary SOURCES boundary.cpp mdbc.cpp)
