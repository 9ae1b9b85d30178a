# The sanitizer preset builds the libraries the tests link and leaves the programs out: their code runs in-process
# in the tests (the rendered-scenes test is the demo's four stages), and the tool and the examples are some of the
# slowest translation units under ASan.
option(C2F_BUILD_PROGRAMS "Build the c2f tool and the example programs (with C2F_BUILD_EXAMPLES)" ON)
find_package(CLI11 CONFIG REQUIRED)

# The tool and the PCL example link PCL, so they are built without -march=native (see c2f_project_options).
function(c2f_example name)
  add_executable(${name} ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  if(TARGET c2f::pcl AND name MATCHES "^(c2f_tool|02_recognize_pcl|04_custom_descriptor)$")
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
c2f_example(05_custom_stage 05_custom_stage.cpp)

c2f_example(c2f_tool c2f/main.cpp)
target_link_libraries(c2f_tool PRIVATE CLI11::CLI11)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(c2f_tool PRIVATE nlohmann_json::nlohmann_json c2f::bop)
# The descriptor index chosen by name (brute_force / hnsw): hnswlib's header may be parsed by one
# translation unit per binary only (it defines globals that are not inline), this library's.
add_library(c2f_index_factory STATIC common/index_factory.cpp)
target_include_directories(c2f_index_factory PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(c2f_index_factory PUBLIC c2f::c2f PRIVATE c2f_warnings)
if(TARGET c2f::hnswlib)
  target_link_libraries(c2f_index_factory PRIVATE c2f::hnswlib)
  target_compile_definitions(c2f_index_factory PRIVATE C2F_HAVE_HNSWLIB)
endif()
target_link_libraries(c2f_tool PRIVATE c2f_index_factory)
# `c2f synth` and `c2f evaluate`: Eigen only (no PCL), shared by the tool and the tests.
add_library(c2f_synth STATIC common/synth.cpp common/evaluate.cpp)
target_include_directories(c2f_synth PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(c2f_synth PUBLIC c2f::c2f PRIVATE c2f::bop nlohmann_json::nlohmann_json c2f_warnings)
target_link_libraries(c2f_tool PRIVATE c2f_synth)
if(TARGET c2f_pcl_workflow)  # defined in the top-level CMakeLists.txt
  target_link_libraries(c2f_tool PRIVATE c2f_pcl_workflow)
  target_compile_definitions(c2f_tool PRIVATE C2F_HAVE_PCL)
  option(C2F_BUILD_PCL_EXAMPLE "Build examples/02_recognize_pcl (the sanitizer build skips it: PCL compiles slowly)" ON)
  if(C2F_BUILD_PCL_EXAMPLE)  # the workflow compiled once (its header-only use: the find_package consumer test)
    c2f_example(02_recognize_pcl 02_recognize_pcl.cpp)
    target_link_libraries(02_recognize_pcl PRIVATE c2f_pcl_workflow)
    # a descriptor of the user's own (PCL's FPFH) through training and recognition
    c2f_example(04_custom_descriptor 04_custom_descriptor.cpp)
    target_link_libraries(04_custom_descriptor PRIVATE c2f_pcl_workflow)
  endif()
endif()
# model files (no OpenCV, no PCL): written by build-model, read by train and the tests
add_library(c2f_model_files STATIC common/model_files.cpp)
target_include_directories(c2f_model_files PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(c2f_model_files PUBLIC c2f::c2f PRIVATE c2f_warnings)
target_link_libraries(c2f_tool PRIVATE c2f_model_files)
if(TARGET c2f::opencv)
  # `c2f build-model`: OpenCV's headers parsed by this one library
  add_library(c2f_opencv_workflow STATIC common/build_model.cpp)
  target_include_directories(c2f_opencv_workflow PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(c2f_opencv_workflow PUBLIC c2f::c2f c2f_model_files PRIVATE c2f::opencv c2f_warnings)
  target_link_libraries(c2f_tool PRIVATE c2f_opencv_workflow)
  target_compile_definitions(c2f_tool PRIVATE C2F_HAVE_OPENCV)
endif()
set_target_properties(c2f_tool PROPERTIES OUTPUT_NAME c2f RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
if(C2F_BUILD_PROGRAMS AND C2F_INSTALL)
  install(TARGETS c2f_tool RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

# `cmake --workflow --preset demo` builds this target: the main job, on data the tool generates itself.
if(TARGET c2f::pcl)
  add_custom_target(demo COMMAND $<TARGET_FILE:c2f_tool> demo --out ${PROJECT_BINARY_DIR}/c2f_demo USES_TERMINAL
                    DEPENDS c2f_tool COMMENT "c2f demo: synth -> train -> recognize -> evaluate on a rendered data set")
else()
  add_custom_target(demo COMMAND $<TARGET_FILE:c2f_tool> features-demo USES_TERMINAL DEPENDS c2f_tool
                    COMMENT "c2f features-demo (PCL not found: the pipeline on synthetic descriptors)")
endif()

if(C2F_BUILD_BENCHMARKS)
  c2f_example(lnbnn_scaling bench/lnbnn_scaling.cpp)
  target_link_libraries(lnbnn_scaling PRIVATE CLI11::CLI11)
  set_target_properties(lnbnn_scaling PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  if(TARGET c2f_pcl_workflow)
    # recognition with a Willow-sized database (35 objects x 37 views), brute force beside (no PCL header parsed)
    add_executable(willow_scale bench/willow_scale.cpp)
    target_link_libraries(willow_scale PRIVATE c2f_pcl_workflow c2f_synth c2f_index_factory CLI11::CLI11 c2f_warnings)
    set_target_properties(willow_scale PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  endif()
  if(TARGET c2f_pcl_workflow AND C2F_BUILD_PCL_BENCHMARKS)
    # c2f against PCL's correspondence-grouping pipeline (PCL's headers parsed by pcl_baseline.cpp only)
    add_library(c2f_pcl_baseline STATIC bench/pcl_baseline.cpp)
    target_include_directories(c2f_pcl_baseline PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
    target_link_libraries(c2f_pcl_baseline PUBLIC c2f_pcl_workflow PRIVATE c2f::pcl c2f_warnings)
    find_package(PCL 1.13 QUIET COMPONENTS recognition registration)
    target_link_libraries(c2f_pcl_baseline PRIVATE ${PCL_RECOGNITION_LIBRARIES} ${PCL_REGISTRATION_LIBRARIES})
    add_executable(end_to_end bench/end_to_end.cpp)
    target_link_libraries(end_to_end PRIVATE c2f_pcl_baseline c2f_synth c2f_index_factory CLI11::CLI11 c2f_warnings)
    set_target_properties(end_to_end PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  endif()
endif()

if(NOT C2F_BUILD_PROGRAMS)
  set_target_properties(c2f_tool 01_minimal 03_custom_index 05_custom_stage PROPERTIES EXCLUDE_FROM_ALL ON)
endif()

if(C2F_BUILD_TESTS AND C2F_BUILD_PROGRAMS)
  add_test(NAME c2f/example_01_minimal COMMAND 01_minimal)
  add_test(NAME c2f/example_03_custom_index COMMAND 03_custom_index)
  add_test(NAME c2f/example_05_custom_stage COMMAND 05_custom_stage)
  add_test(NAME c2f/tool_features_demo_small COMMAND c2f_tool features-demo --objects 4 --scenes 2)
  if(TARGET c2f_pcl_workflow)
    # the tool refuses bad input with a message and a non-zero exit
    add_test(NAME c2f/tool_refuses_missing_database COMMAND c2f_tool recognize --db /nonexistent.c2f --scene x.pcd)
    set_tests_properties(c2f/tool_refuses_missing_database PROPERTIES PASS_REGULAR_EXPRESSION "c2f: cannot read database .*no such file")
    add_test(NAME c2f/tool_refuses_missing_model COMMAND c2f_tool train --models /nonexistent --out x.c2f)
    set(C2F_MILK ${PROJECT_SOURCE_DIR}/../shared/data/milk)
    if(NOT TARGET 02_recognize_pcl)
    elseif(EXISTS ${C2F_MILK}/milk_scene.pcd)  # real data beside the checkout (CI has it)
      add_test(NAME c2f/example_02_recognize_pcl COMMAND 02_recognize_pcl ${C2F_MILK}/milk_model.pcd ${C2F_MILK}/milk_scene.pcd)
      set_tests_properties(c2f/example_02_recognize_pcl PROPERTIES PASS_REGULAR_EXPRESSION "(^|\n)1 detection\\(s\\)\nmilk_model")
      # the carton found by its FPFH correspondences within 1 cm / 5 degrees of its reference pose, nothing else,
      # with at least 10 RANSAC inliers: random descriptors in FPFH's place give the same pose from 5 (RANSAC over
      # their 1,300 chance pairs, then ICP), FPFH 33
      add_test(NAME c2f/example_04_custom_descriptor
               COMMAND 04_custom_descriptor ${C2F_MILK}/milk_model.pcd ${C2F_MILK}/milk_scene.pcd
                       ${C2F_MILK}/milk_reference_pose.txt)
      set_tests_properties(c2f/example_04_custom_descriptor PROPERTIES
                           PASS_REGULAR_EXPRESSION "(^|\n)1 detection\\(s\\)\nmilk_model score [0-9.]+, [1-9][0-9]+ RANSAC inliers[^\n]*\n[^\n]*\n[^\n]*\n[^\n]*\n[^\n]*\n  correct: ")
      if(TARGET c2f::hnswlib)  # the graph index stored with the database at training
        add_test(NAME c2f/tool_stored_graph
                 COMMAND ${CMAKE_COMMAND} -DTOOL=$<TARGET_FILE:c2f_tool> -DMODEL=${C2F_MILK}/milk_model.pcd
                         -DSCENE=${C2F_MILK}/milk_scene.pcd -DWORK=${CMAKE_CURRENT_BINARY_DIR}/stored_graph
                         -P ${PROJECT_SOURCE_DIR}/tests/tools/stored_graph.cmake)
        set_tests_properties(c2f/tool_stored_graph PROPERTIES
                             ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:alloc_dealloc_mismatch=0")
      endif()
    else()
      message(STATUS "c2f: ../shared/data absent: the 02_recognize_pcl test on the milk scene is skipped")
    endif()
    set_tests_properties(c2f/tool_refuses_missing_model PROPERTIES PASS_REGULAR_EXPRESSION "c2f: --models .*no such file or directory")
    # untrusted input through the tool: each kind exits 2 with a message that names the problem (the same
    # inputs in-process, under the sanitizers: tests/io/test_cloud_file.cpp, tests/adapters/pcl/test_pcl.cpp)
    set(bad ${PROJECT_SOURCE_DIR}/tests/data/bad)
    function(c2f_tool_refuses name regex)
      add_test(NAME c2f/tool_refuses/${name}
               COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:c2f_tool>;${ARGN}" -DEXIT=2 "-DREGEX=${regex}"
                       -DWORK=${CMAKE_CURRENT_BINARY_DIR}/refuses/${name}
                       -P ${PROJECT_SOURCE_DIR}/tests/tools/expect_error.cmake)
    endfunction()
    c2f_tool_refuses(empty_pcd "zero.pcd' is not a PCD file" train --models ${bad}/zero.pcd --out db.c2f)
    c2f_tool_refuses(text_pcd "text.pcd' is not a PCD file" train --models ${bad}/text.pcd --out db.c2f)
    c2f_tool_refuses(points_negative "POINTS '-5' is not a whole number" train --models ${bad}/points_negative.pcd --out db.c2f)
    c2f_tool_refuses(nan_option "--scene-keypoint-radius nan is not a finite number"
                     train --models ${bad}/text.pcd --out db.c2f --scene-keypoint-radius nan)
    c2f_tool_refuses(database_into_missing_folder "the folder '/nonexistent_c2f' does not exist"
                     train --models ${bad}/text.pcd --out /nonexistent_c2f/db.c2f)
    c2f_tool_refuses(image_into_missing_folder "--image .*the folder '/nonexistent_c2f' does not exist"
                     recognize --db db.c2f --scene ${bad}/text.pcd --image /nonexistent_c2f/o.png)
    c2f_tool_refuses(detections_into_missing_folder "--out .*the folder '/nonexistent_c2f' does not exist"
                     recognize --db db.c2f --scene ${bad}/text.pcd --out /nonexistent_c2f/o.json)
    c2f_tool_refuses(symmetry_centre_empty "symmetry centre of 'a' must be 3 numbers"
                     evaluate --gt ${bad}/gt_centre_empty.json --detections ${bad}/detections.json)
    c2f_tool_refuses(symmetry_centre_short "symmetry centre of 'a' must be 3 numbers"
                     evaluate --gt ${bad}/gt_centre_short.json --detections ${bad}/detections.json)
    c2f_tool_refuses(symmetry_order_huge "symmetry order of 'a' must be -1 .*got 2000000000"
                     evaluate --gt ${bad}/gt_order_huge.json --detections ${bad}/detections.json)
    c2f_tool_refuses(ply_count_not_a_number "element vertex count '1e11' is not a whole number"
                     evaluate --gt ${bad}/gt_bad_mesh.json --detections ${bad}/detections.json)
    c2f_tool_refuses(ply_count_huge "element junk count 1000000000000000000 is over the limit"
                     synth --meshes ${bad}/junk_1e18 --out synth --scenes 1 --views 1 --training-views 1)
    # the demo's four stages end to end on a tiny rendered set (its quality: the PCL test "rendered scenes");
    # the exact index: building the graph (the demo's default) doubles the test's time under ASan
    add_test(NAME c2f/tool_demo_tiny COMMAND c2f_tool demo --objects 2 --scenes 1 --views 1 --index brute_force
                                             --out ${CMAKE_CURRENT_BINARY_DIR}/demo_tiny)
    # (ASan: PCL allocates clouds with malloc that our code deletes, as for the PCL tests in tests/)
    set_tests_properties(c2f/tool_demo_tiny PROPERTIES PASS_REGULAR_EXPRESSION "\\[4/4\\] evaluate\nTable 1 \\(1 scenes" TIMEOUT 900
                         COST 500 ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:alloc_dealloc_mismatch=0")
  endif()
endif()
