# A downstream project: builds against an installed c2f with find_package.
cmake_minimum_required(VERSION 3.21)
project(c2f_consumer LANGUAGES CXX)
find_package(c2f 0.1 CONFIG REQUIRED OPTIONAL_COMPONENTS opencv)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE c2f::c2f)
if(TARGET c2f::opencv)  # the component, where the installed c2f has it
  target_sources(consumer PRIVATE opencv_part.cpp)
  target_link_libraries(consumer PRIVATE c2f::opencv)
  target_compile_definitions(consumer PRIVATE CONSUMER_WITH_OPENCV)
endif()
