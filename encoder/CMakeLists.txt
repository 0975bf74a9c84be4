# ossify_encoder: MeshAnimation -> Rig. Offline; Eigen for the maths.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
add_library(ossify_encoder STATIC
  src/rigid_record.cpp
  src/face_clustering.cpp
  src/skin_weights.cpp
  src/mesh_edges.cpp
  src/piece_bridges.cpp
  src/row_product.cpp
  src/joint_attachment.cpp
  src/refinement.cpp
  src/transform_newton.cpp
  src/weight_steps.cpp
  src/affine_bound.cpp
  src/bone_reseeding.cpp
  src/skeleton.cpp
  src/skeleton_evaluation.cpp
  src/available_memory.cpp
  src/encode.cpp
  src/parallel.cpp)
# merged_rigid_errors' AVX2 lanes reproduce the scalar rigid_error bit for bit only if neither
# side fuses a multiply and an add (a -march build would let the compiler do it to either).
set_source_files_properties(src/rigid_record.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
target_include_directories(ossify_encoder PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ossify_encoder PUBLIC ossify_rig PRIVATE Eigen3::Eigen Threads::Threads)
ossify_set_warnings(ossify_encoder)
set_target_properties(ossify_encoder PROPERTIES EXPORT_NAME encoder)
add_library(ossify::encoder ALIAS ossify_encoder)
install(TARGETS ossify_encoder EXPORT ossifyTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ossify DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
