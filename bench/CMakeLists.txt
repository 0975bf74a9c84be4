# Benchmarks: Google Benchmark for hot loops; dataset tables are scripts beside this file.
find_package(benchmark REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
add_executable(bench_encoder bench_encoder.cpp)
target_link_libraries(bench_encoder PRIVATE ossify_encoder ossify_io benchmark::benchmark Eigen3::Eigen)
target_compile_definitions(bench_encoder PRIVATE OSSIFY_DEFAULT_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
ossify_set_warnings(bench_encoder)

add_executable(bench_rig_file bench_rig_file.cpp)
target_link_libraries(bench_rig_file PRIVATE ossify_rig benchmark::benchmark)
ossify_set_warnings(bench_rig_file)

add_executable(bench_runtime bench_runtime.cpp)
target_link_libraries(bench_runtime PRIVATE ossify_runtime benchmark::benchmark)
ossify_set_warnings(bench_runtime)

add_executable(bench_interchange bench_interchange.cpp)
target_link_libraries(bench_interchange PRIVATE ossify_io benchmark::benchmark)
target_compile_definitions(bench_interchange PRIVATE OSSIFY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
ossify_set_warnings(bench_interchange)
