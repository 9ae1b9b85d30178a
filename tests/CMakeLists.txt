find_package(Catch2 2.13 REQUIRED)
include(Catch)

# Catch2's main, compiled once for the three test binaries (it is one of the slower translation units), at -O1
# and without the sanitizers' checks: the runner's speed does not show in the tests' times, its compile time does
# in CI's, and it is not the code under test.
add_library(c2f_catch_main OBJECT main.cpp)
target_compile_options(c2f_catch_main PRIVATE "$<$<CXX_COMPILER_ID:GNU,Clang>:-O1;-fno-sanitize=all>")
target_link_libraries(c2f_catch_main PUBLIC Catch2::Catch2)

# The order of the translation units here is the order Ninja starts them in once their inputs are there: the
# slowest first, so that no long one is left to compile alone at the end of a 2-core build
# (docs/history/ci_time.md). This folder is added before examples/, whose libraries (c2f_synth, c2f_model_files)
# the binaries link by name; C2F_BUILD_EXAMPLES says whether they will be there.

# PCL tests: a second binary (PCL headers compile slowly), built without -march=native like PCL itself.
if(TARGET c2f_pcl_workflow)
  add_executable(c2f_pcl_tests adapters/pcl/test_pcl.cpp)
  target_include_directories(c2f_pcl_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR})
  target_compile_definitions(c2f_pcl_tests PRIVATE C2F_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(c2f_pcl_tests PRIVATE c2f_pcl_workflow c2f_synth c2f_model_files c2f::pcl c2f::bop c2f_catch_main c2f_warnings)
  if(TARGET c2f::opencv)  # a model built from rendered frames, trained and recognised
    target_link_libraries(c2f_pcl_tests PRIVATE c2f::opencv)
    target_compile_definitions(c2f_pcl_tests PRIVATE C2F_TEST_OPENCV)
  endif()
  # Debian's PCL is built as C++14, where PCL_MAKE_ALIGNED_OPERATOR_NEW gives point clouds Eigen's
  # operator new (malloc); in C++17 code the same class has none, so a cloud PCL allocates and our
  # shared_ptr deletes goes malloc -> operator delete: benign with glibc, but ASan aborts on it.
  # COST: ctest -j starts the costliest tests first; without it (a fresh clone has no cost data) the
  # end-to-end PCL tests, 7-8 minutes each under ASan, start last and run alone at the end.
  catch_discover_tests(c2f_pcl_tests TEST_PREFIX "c2f/pcl/" PROPERTIES TIMEOUT 900 COST 1000
                       ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:alloc_dealloc_mismatch=0")
endif()

# One test binary for the core (few binaries: link and discovery time), adapters appended when found. Its
# sources compile as two unity translation units (CMake's UNITY_BUILD, in the order listed: the core's eight
# slowest, then the rest): nearly every one includes the recogniser's headers, which are then parsed and their
# templates instantiated once per batch instead of once per file. Turn C2F_UNITY_TESTS off to compile them one by
# one (quicker to rebuild after an edit to one test file, slower from scratch).
option(C2F_UNITY_TESTS "Compile the core test binary's sources as two unity translation units" ON)
add_executable(c2f_tests pipeline/test_recognizer.cpp registration/test_registration.cpp search/test_lnbnn.cpp
                         recognition/test_fine.cpp verification/test_verification.cpp io/test_database_file.cpp
                         registration/test_ppf.cpp search/test_indices.cpp io/test_cloud_file.cpp
                         recognition/test_voting.cpp core/test_traits.cpp)
target_include_directories(c2f_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR})
target_link_libraries(c2f_tests PRIVATE c2f::c2f c2f_catch_main c2f_project_options)
if(TARGET c2f::hnswlib)
  target_sources(c2f_tests PRIVATE adapters/test_hnswlib.cpp)
  target_link_libraries(c2f_tests PRIVATE c2f::hnswlib)
endif()
if(TARGET c2f::faiss)
  target_sources(c2f_tests PRIVATE adapters/test_faiss.cpp)
  target_link_libraries(c2f_tests PRIVATE c2f::faiss)
endif()
if(TARGET c2f::opencv)
  target_sources(c2f_tests PRIVATE adapters/opencv/test_opencv.cpp)
  target_link_libraries(c2f_tests PRIVATE c2f::opencv)
endif()
if(TARGET c2f::bop)
  target_sources(c2f_tests PRIVATE adapters/test_bop.cpp)
  target_link_libraries(c2f_tests PRIVATE c2f::bop)
  if(TARGET c2f::opencv)
    target_compile_definitions(c2f_tests PRIVATE C2F_TEST_BOP_OPENCV)
  endif()
endif()
target_compile_definitions(c2f_tests PRIVATE C2F_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(c2f_tests PROPERTIES UNITY_BUILD ${C2F_UNITY_TESTS} UNITY_BUILD_BATCH_SIZE 8)
catch_discover_tests(c2f_tests TEST_PREFIX "c2f/" PROPERTIES TIMEOUT 600)

# The tool's own parts without PCL (synth, evaluate, plots): built without -march=native like the
# library c2f_synth they test (Eigen's fixed-size types must have one layout across translation units);
# and, so, the SIMD kernels that programs built for generic x86-64 pick at run time (search/test_generic_build.cpp).
if(C2F_BUILD_EXAMPLES)  # c2f_synth
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(c2f_tool_tests tools/test_synth.cpp tools/test_evaluate.cpp tools/test_plot.cpp
                                search/test_generic_build.cpp)
  target_include_directories(c2f_tool_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR})
  target_compile_definitions(c2f_tool_tests PRIVATE C2F_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(c2f_tool_tests PRIVATE c2f_synth nlohmann_json::nlohmann_json c2f_catch_main c2f_warnings)
  catch_discover_tests(c2f_tool_tests TEST_PREFIX "c2f/tool/" PROPERTIES TIMEOUT 600)
endif()

if(C2F_CONSUMER_TEST AND C2F_BUILD_EXAMPLES AND C2F_INSTALL)
  # Installs this build into a scratch prefix and builds examples/consumer against it with find_package(c2f),
  # every component that was built; with PCL, its header-only workflow must give c2f recognize's detections
  # on the milk scene (real data beside the checkout).
  set(consumer_args)
  if(TARGET c2f::pcl)  # the tool has its PCL commands (run by the test; C2F_BUILD_PROGRAMS=OFF leaves it unbuilt)
    set(consumer_args -DTOOL=$<TARGET_FILE:c2f_tool> -DMODELS=${PROJECT_SOURCE_DIR}/../shared/data/milk/milk_model.pcd
                      -DSCENE=${PROJECT_SOURCE_DIR}/../shared/data/milk/milk_scene.pcd)
  endif()
  string(REPLACE ";" "," components "${c2f_components}")
  add_test(NAME c2f/consumer_find_package
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}/examples/consumer
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer -DCOMPONENTS=${components} ${consumer_args}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer_test.cmake)
  # COST: the longest test with the BOP one (it compiles the header-only workflow); started first
  set_tests_properties(c2f/consumer_find_package PROPERTIES TIMEOUT 900 COST 2000)
endif()

if(TARGET docs)
  # the API reference of the public headers builds without a Doxygen warning (cmake/docs.cmake)
  add_test(NAME c2f/docs_without_warnings COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --target docs)
endif()
