# ossify_rig: the data model and the .oss rig file codec. A game links it with the runtime, so its
# only dependencies are meshoptimizer and zstd (the rig file's entropy stage).
find_package(zstd REQUIRED)
add_library(ossify_rig STATIC
  src/atomic_file.cpp
  src/clip.cpp
  src/crc32.cpp
  src/entropy_stage.cpp
  src/mesh_animation.cpp
  src/metrics.cpp
  src/rig_file.cpp
  src/rig_reconstruction.cpp
  src/skin_unorm16.cpp
  src/source_link.cpp
  src/track_precision.cpp
  src/utf8_text.cpp
  src/vertex_animation_baseline.cpp
  src/weld.cpp)
target_include_directories(ossify_rig PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ossify_rig PUBLIC meshoptimizer::meshoptimizer PRIVATE zstd::libzstd_shared)
ossify_set_warnings(ossify_rig)
add_library(ossify::rig ALIAS ossify_rig)

# ossify_io: mesh-animation readers and writers, glTF bake and export, DCC script export; FBX and
# Collada through assimp.
find_package(TinyGLTF REQUIRED)
find_package(assimp REQUIRED)
add_library(ossify_io STATIC
  src/assimp_bake.cpp
  src/obj_mesh.cpp
  src/obj_sequence.cpp
  src/point_cache.cpp
  src/gltf_bake.cpp
  src/gltf_export.cpp
  src/source_look.cpp
  src/dcc_scripts.cpp
  src/load_animation.cpp)
target_link_libraries(ossify_io PUBLIC ossify_rig PRIVATE TinyGLTF::TinyGLTF assimp::assimp Threads::Threads)
ossify_set_warnings(ossify_io)
add_library(ossify::io ALIAS ossify_io)

install(TARGETS ossify_rig ossify_io EXPORT ossifyTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ossify DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set_target_properties(ossify_rig PROPERTIES EXPORT_NAME rig)
set_target_properties(ossify_io PROPERTIES EXPORT_NAME io)
