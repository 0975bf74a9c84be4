# ossify_runtime: what a game links. Rig -> palette -> skinned vertices. GLM for the maths; never
# Eigen, tinygltf or the encoder.
add_library(ossify_runtime STATIC
  src/player.cpp
  src/skinning_job.cpp
  src/fast_skinning_job.cpp
  src/worker_pool.cpp)
target_include_directories(ossify_runtime PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ossify_runtime PUBLIC ossify_rig Threads::Threads)
ossify_set_warnings(ossify_runtime)
set_target_properties(ossify_runtime PROPERTIES EXPORT_NAME runtime)
add_library(ossify::runtime ALIAS ossify_runtime)
install(TARGETS ossify_runtime EXPORT ossifyTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ossify DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
