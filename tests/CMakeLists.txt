find_package(GTest REQUIRED)
include(GoogleTest)

# Data tests read OSSIFY_DATA_DIR (default ../shared/data beside the checkout) and the archives
# extracted from it by the `extract_data` fixture into the build tree.
set(OSSIFY_DEFAULT_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data")
set(OSSIFY_EXTRACTED_DIR "${CMAKE_BINARY_DIR}/data")

# Extracts into the build tree, reading $OSSIFY_DATA_DIR at test time (default beside the checkout).
add_test(NAME extract_data
  COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/extract_data.sh ${OSSIFY_EXTRACTED_DIR} ${OSSIFY_DEFAULT_DATA_DIR})
set_tests_properties(extract_data PROPERTIES FIXTURES_SETUP data)

function(ossify_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main Threads::Threads)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    OSSIFY_DEFAULT_DATA_DIR="${OSSIFY_DEFAULT_DATA_DIR}"
    OSSIFY_EXTRACTED_DIR="${OSSIFY_EXTRACTED_DIR}"
    OSSIFY_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    OSSIFY_CLI="$<TARGET_FILE:ossify>"
    $<$<BOOL:${OSSIFY_SANITIZE}>:OSSIFY_SANITIZED=1>)
  ossify_set_warnings(${name})
  gtest_discover_tests(${name} PROPERTIES FIXTURES_REQUIRED data DISCOVERY_TIMEOUT 60)
endfunction()

find_package(TinyGLTF REQUIRED)
find_package(assimp REQUIRED)
ossify_add_test(test_formats
  SOURCES test_obj.cpp test_point_cache.cpp test_gltf.cpp test_weld.cpp test_rig_file.cpp test_clips.cpp test_baseline.cpp test_interchange.cpp test_atomic_file.cpp test_source_look.cpp test_assimp.cpp
  LIBS ossify_io TinyGLTF::TinyGLTF assimp::assimp)
ossify_add_test(test_cli SOURCES test_cli.cpp LIBS ossify_io)
add_dependencies(test_cli ossify)

# The installed package works for an outside project: install into a scratch prefix, then
# configure, build and run tests/package against it.
# A sanitized build installs sanitized static libraries, so the outside project links the runtime too.
set(OSSIFY_OUTSIDE_FLAGS "")
if(OSSIFY_SANITIZE)
  set(OSSIFY_OUTSIDE_FLAGS "-fsanitize=address,undefined")
endif()
add_test(NAME package_config
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package/check.sh ${CMAKE_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/package
          "${OSSIFY_OUTSIDE_FLAGS}")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
ossify_add_test(test_encoder SOURCES test_clustering.cpp test_skinning.cpp test_skeleton.cpp test_pieces.cpp test_weight_steps.cpp test_affine_bound.cpp test_track_precision.cpp LIBS ossify_encoder ossify_io Eigen3::Eigen)
ossify_add_test(test_runtime SOURCES test_runtime.cpp test_animation_jobs.cpp LIBS ossify_runtime ossify_encoder ossify_io)
# Its own binary: it replaces the global operator new to count allocations.
ossify_add_test(test_hot_path SOURCES test_hot_path.cpp LIBS ossify_runtime ossify_rig)

# The Khronos glTF validator on our exports (skips, exit 77, without Node or the npm registry).
add_test(NAME gltf_validator
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/interchange/gltf_validator.sh $<TARGET_FILE:ossify>
          ${CMAKE_CURRENT_BINARY_DIR}/interchange ${PROJECT_SOURCE_DIR} ${OSSIFY_EXTRACTED_DIR})
set_tests_properties(gltf_validator PROPERTIES SKIP_RETURN_CODE 77 FIXTURES_REQUIRED data)

# README command 1 in CI: the demo runs on the bundled CesiumMan and its outputs check out.
add_test(NAME demo
  COMMAND bash -c "OSSIFY_CLI='$<TARGET_FILE:ossify>' bash '${PROJECT_SOURCE_DIR}/scripts/demo.sh' '${CMAKE_CURRENT_BINARY_DIR}/demo' >/dev/null && python3 '${CMAKE_CURRENT_SOURCE_DIR}/demo_check.py' '$<TARGET_FILE:ossify>' '${CMAKE_CURRENT_BINARY_DIR}/demo' '${CMAKE_CURRENT_BINARY_DIR}/interchange/node/node_modules'")
set_tests_properties(demo PROPERTIES DEPENDS gltf_validator)

# Every command of the README's sh blocks, so that the README cannot go stale.
add_test(NAME readme_commands
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/readme_commands.sh ${PROJECT_SOURCE_DIR} $<TARGET_FILE:ossify>
          ${CMAKE_CURRENT_BINARY_DIR}/readme_commands)
