# The engine: fields, neighbour search, graphs, modules, profiling, I/O, time loop. No physics.
file(GLOB_RECURSE SABO_ENGINE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/data/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/neighbor/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/graph/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/module/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/profile/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/runtime/*.cpp)
# scripts/open_in_paraview.py compiled in: every output folder gets a copy (SnapshotWriter).
file(READ ${PROJECT_SOURCE_DIR}/scripts/open_in_paraview.py SABO_PARAVIEW_PY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/scripts/open_in_paraview.py)
configure_file(io/paraview_script.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/paraview_script.cpp @ONLY)
# Shared so that out-of-tree plugins (--plugin lib.so) link against the same engine symbols.
add_library(sabo_engine SHARED ${SABO_ENGINE_SOURCES}
  ${CMAKE_CURRENT_BINARY_DIR}/paraview_script.cpp)
target_include_directories(sabo_engine PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/engine>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/sabo>)
target_include_directories(sabo_engine SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS})
target_link_libraries(sabo_engine
  PUBLIC TBB::tbb Eigen3::Eigen spdlog::spdlog tomlplusplus::tomlplusplus
  PRIVATE ${CMAKE_DL_LIBS} nlohmann_json::nlohmann_json)
if(SABO_HDF5_ARCHIVE)
  # HDF5 from the archive (top-level CMakeLists.txt): its symbols stay undefined here and each
  # executable that links the engine links the archive after it; shared libraries (plugins)
  # that link the engine do not, they bind to the executable's copy too.
  foreach(l ${SABO_HDF5_ARCHIVE})
    target_link_libraries(sabo_engine INTERFACE
      "$<$<STREQUAL:$<TARGET_PROPERTY:TYPE>,EXECUTABLE>:${l}>")
  endforeach()
else()
  target_link_libraries(sabo_engine PRIVATE ${HDF5_C_LIBRARIES})
endif()
target_compile_definitions(sabo_engine PUBLIC SABO_VERSION="${PROJECT_VERSION}"
  SABO_BUILD_TYPE="${CMAKE_BUILD_TYPE}" SABO_COMPILER="${CMAKE_CXX_COMPILER_ID}-${CMAKE_CXX_COMPILER_VERSION}"
  SABO_ARCH_BUILT="${SABO_ARCH_BUILT}" SABO_SOURCE_ID="${SABO_SOURCE_ID}")
if(SABO_CHECKED)
  # The checked build's NodeContext and Shared carry their checks: a plugin built against an
  # installed checked engine must see the same layout.
  target_compile_definitions(sabo_engine INTERFACE SABO_CHECKED SABO_SANITIZED)
endif()
