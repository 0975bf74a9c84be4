# libFuzzer target for the rig loader; needs clang (scripts/fuzz.sh configures it).
add_executable(fuzz_rig_loader fuzz_rig_loader.cpp)
target_compile_options(fuzz_rig_loader PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
target_link_options(fuzz_rig_loader PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(fuzz_rig_loader PRIVATE ossify_io)

add_executable(make_seed_corpus make_seed_corpus.cpp)
target_link_libraries(make_seed_corpus PRIVATE ossify_io)

# libFuzzer target for the mesh-animation readers (OBJ, PC2, MDD, glTF, FBX and Collada), through
# ossify_io.
add_executable(fuzz_input_readers fuzz_input_readers.cpp)
target_compile_options(fuzz_input_readers PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
target_link_options(fuzz_input_readers PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(fuzz_input_readers PRIVATE ossify_io)

# libFuzzer target for the encoder on small decoded animations.
add_executable(fuzz_encoder fuzz_encoder.cpp)
target_compile_options(fuzz_encoder PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
target_link_options(fuzz_encoder PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(fuzz_encoder PRIVATE ossify_encoder)
