find_package(CLI11 CONFIG REQUIRED)

function(c2f_example name)
  add_executable(${name} ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE c2f::c2f c2f_project_options)
  if(TARGET c2f::hnswlib)
    target_link_libraries(${name} PRIVATE c2f::hnswlib)
    target_compile_definitions(${name} PRIVATE C2F_HAVE_HNSWLIB)
  endif()
endfunction()

c2f_example(01_minimal 01_minimal.cpp)
c2f_example(03_custom_index 03_custom_index.cpp)

c2f_example(c2f_tool c2f/main.cpp)
target_link_libraries(c2f_tool PRIVATE CLI11::CLI11)
set_target_properties(c2f_tool PROPERTIES OUTPUT_NAME c2f RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
install(TARGETS c2f_tool RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# `cmake --workflow --preset demo` builds this target: the main job, on data the tool generates itself.
add_custom_target(demo COMMAND $<TARGET_FILE:c2f_tool> demo USES_TERMINAL DEPENDS c2f_tool
                  COMMENT "c2f demo: the whole pipeline on generated objects and scenes")

if(C2F_BUILD_BENCHMARKS)
  c2f_example(lnbnn_scaling bench/lnbnn_scaling.cpp)
  target_link_libraries(lnbnn_scaling PRIVATE CLI11::CLI11)
  set_target_properties(lnbnn_scaling PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()

if(C2F_BUILD_TESTS)
  add_test(NAME c2f/example_01_minimal COMMAND 01_minimal)
  add_test(NAME c2f/example_03_custom_index COMMAND 03_custom_index)
  add_test(NAME c2f/tool_demo_small COMMAND c2f_tool demo --objects 4 --scenes 2)
endif()
