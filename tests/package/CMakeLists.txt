# A tiny outside project: it sees Ossify only through the installed package.
cmake_minimum_required(VERSION 3.25)
project(ossify_outside LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(ossify REQUIRED)
add_executable(outside main.cpp)
target_link_libraries(outside PRIVATE ossify::io ossify::encoder ossify::runtime)
