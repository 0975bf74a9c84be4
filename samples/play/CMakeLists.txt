# A game-side sample: links only the runtime (and the rig-file code it carries), found through the
# installed package.
cmake_minimum_required(VERSION 3.25)
project(ossify_play LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(ossify REQUIRED)
add_executable(play main.cpp)
target_link_libraries(play PRIVATE ossify::runtime)
