sabo_module(NAME probes SOURCES probes.cpp gauges.cpp)
