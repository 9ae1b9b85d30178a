# A downstream project: builds against an installed c2f with find_package.
cmake_minimum_required(VERSION 3.21)
project(c2f_consumer LANGUAGES CXX)
find_package(c2f 0.1 CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE c2f::c2f)
