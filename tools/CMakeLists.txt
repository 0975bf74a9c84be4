add_executable(ossify ossify_main.cpp cmd_info.cpp cmd_convert.cpp cmd_encode.cpp cmd_add_clip.cpp cmd_eval.cpp cmd_export.cpp cmd_render.cpp)
# PNG output through Debian's libstb (stb_image_write), a shared library with the implementation.
find_library(OSSIFY_STB_LIBRARY stb REQUIRED)
target_link_libraries(ossify PRIVATE ossify_io ossify_encoder ossify_runtime ${OSSIFY_STB_LIBRARY})
ossify_set_warnings(ossify)
install(TARGETS ossify RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
