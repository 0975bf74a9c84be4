add_executable(ossify ossify_main.cpp cmd_info.cpp cmd_convert.cpp cmd_encode.cpp cmd_eval.cpp cmd_export.cpp)
target_link_libraries(ossify PRIVATE ossify_io ossify_encoder ossify_runtime)
ossify_set_warnings(ossify)
install(TARGETS ossify RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
