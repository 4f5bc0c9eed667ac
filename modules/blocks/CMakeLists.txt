sabo_module(NAME blocks SOURCES blocks.cpp blocks_setup.cpp body_motion.cpp contact_forces.cpp dem_subcycle.cpp blocks_output.cpp)
