find_package(CLI11 CONFIG REQUIRED)

# The tool and the PCL example link PCL, so they are built without -march=native (see c2f_project_options).
function(c2f_example name)
  add_executable(${name} ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  if(TARGET c2f::pcl AND (name STREQUAL "c2f_tool" OR name STREQUAL "02_recognize_pcl"))
    target_link_libraries(${name} PRIVATE c2f::c2f c2f_warnings)
  else()
    target_link_libraries(${name} PRIVATE c2f::c2f c2f_project_options)
  endif()
  if(TARGET c2f::hnswlib)
    target_link_libraries(${name} PRIVATE c2f::hnswlib)
    target_compile_definitions(${name} PRIVATE C2F_HAVE_HNSWLIB)
  endif()
endfunction()

c2f_example(01_minimal 01_minimal.cpp)
c2f_example(03_custom_index 03_custom_index.cpp)

c2f_example(c2f_tool c2f/main.cpp)
target_link_libraries(c2f_tool PRIVATE CLI11::CLI11)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(c2f_tool PRIVATE nlohmann_json::nlohmann_json)
if(TARGET c2f::pcl)
  # PCL's heavy headers are parsed by this one library, shared by the tool and the PCL tests.
  add_library(c2f_pcl_workflow STATIC common/pcl_workflow.cpp)
  target_include_directories(c2f_pcl_workflow PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(c2f_pcl_workflow PUBLIC c2f::c2f PRIVATE c2f::pcl nlohmann_json::nlohmann_json c2f_warnings)
  target_link_libraries(c2f_tool PRIVATE c2f_pcl_workflow)
  target_compile_definitions(c2f_tool PRIVATE C2F_HAVE_PCL)
  c2f_example(02_recognize_pcl 02_recognize_pcl.cpp)
  target_link_libraries(02_recognize_pcl PRIVATE c2f::pcl)
endif()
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
  if(TARGET c2f_pcl_workflow)
    # the tool refuses bad input with a message and a non-zero exit
    add_test(NAME c2f/tool_refuses_missing_database COMMAND c2f_tool recognize --db /nonexistent.c2f --scene x.pcd)
    set_tests_properties(c2f/tool_refuses_missing_database PROPERTIES PASS_REGULAR_EXPRESSION "c2f: cannot read database .*no such file")
    add_test(NAME c2f/tool_refuses_missing_model COMMAND c2f_tool train --models /nonexistent --out x.c2f)
    set_tests_properties(c2f/tool_refuses_missing_model PROPERTIES PASS_REGULAR_EXPRESSION "c2f: --models .*no such file or directory")
  endif()
endif()
