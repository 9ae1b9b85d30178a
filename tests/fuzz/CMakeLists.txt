# libFuzzer harnesses of the readers of untrusted files: PCD/PLY clouds (through PCL's readers), the
# database, and the JSON/CSV files of c2f evaluate and BOP. Built with -fsanitize=fuzzer beside the build's
# own sanitizers; each runs as a test for C2F_FUZZ_SECONDS from the seeds in seeds/ and ../shared/data, after
# the inputs in regressions/ (what earlier runs found, each fixed) once each.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "C2F_BUILD_FUZZERS needs clang (libFuzzer); this build uses ${CMAKE_CXX_COMPILER_ID}")
endif()
set(C2F_FUZZ_SECONDS 15 CACHE STRING "Seconds each fuzzer runs as a test")
set(shared_data ${PROJECT_SOURCE_DIR}/../shared/data)

# c2f_fuzzer(NAME SOURCES... SEEDS dirs...): the harness NAME, and the test c2f/fuzz/NAME running it.
function(c2f_fuzzer name)
  cmake_parse_arguments(F "" "REGRESSIONS" "SOURCES;SEEDS;LIBS" ${ARGN})
  add_executable(${name} ${F_SOURCES})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/examples)
  target_link_libraries(${name} PRIVATE c2f::c2f c2f_warnings ${F_LIBS})
  add_test(NAME c2f/fuzz/${name}
           COMMAND ${CMAKE_COMMAND} -DFUZZER=$<TARGET_FILE:${name}> -DSECONDS=${C2F_FUZZ_SECONDS}
                   -DCORPUS=${CMAKE_CURRENT_BINARY_DIR}/corpus/${name} "-DSEEDS=${F_SEEDS}"
                   -DREGRESSIONS=${CMAKE_CURRENT_SOURCE_DIR}/regressions/${F_REGRESSIONS}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.cmake)
  set_tests_properties(c2f/fuzz/${name} PROPERTIES TIMEOUT 600 LABELS fuzz
                       ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:alloc_dealloc_mismatch=0")
endfunction()

c2f_fuzzer(fuzz_database SOURCES fuzz_database.cpp SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/seeds/database REGRESSIONS database)
if(TARGET c2f::bop AND TARGET c2f_synth)
  # the readers of c2f evaluate come from c2f_synth, compiled once for the tests and this harness: evaluate.cpp
  # with libFuzzer's coverage instrumentation, so that the fuzzer sees their branches (synth.cpp without it)
  set_source_files_properties(${PROJECT_SOURCE_DIR}/examples/common/evaluate.cpp TARGET_DIRECTORY c2f_synth
                              PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
  c2f_fuzzer(fuzz_json REGRESSIONS json SOURCES fuzz_json.cpp
             SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/seeds/json ${shared_data}/ycbv_bop/models/models_info.json
                   ${shared_data}/ycbv_bop/test/000001/scene_camera.json ${shared_data}/ycbv_bop/test/000001/scene_gt.json
             LIBS c2f_synth c2f::bop)
endif()
if(TARGET c2f::pcl)
  c2f_fuzzer(fuzz_cloud REGRESSIONS cloud SOURCES fuzz_cloud.cpp
             SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/seeds/cloud ${shared_data}/milk/milk_model.pcd ${shared_data}/ycbv_bop/models
             LIBS c2f::pcl)
endif()
