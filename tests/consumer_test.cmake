# An installed c2f used from outside the tree (examples/consumer), with every component that was built:
#   cmake -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... -DCOMPONENTS=a,b [-DTOOL=c2f -DMODELS="files" -DSCENE=file]
#         -P consumer_test.cmake
# 1. install into WORK_DIR/prefix, build the consumer against it (find_package(c2f COMPONENTS ...)), run it;
# 2. with the pcl component and SCENE present: the consumer's header-only workflow trains from a folder of the
#    model files MODELS and recognises SCENE; its detections file must equal that of `c2f train` + `c2f recognize`,
#    byte for byte;
# 3. the build folder's own export (c2f_DIR=BUILD_DIR): the consumer configured against it (every component's
#    target found), its core program built and run.
cmake_minimum_required(VERSION 3.21)  # policies of the project (IN_LIST)
file(REMOVE_RECURSE ${WORK_DIR})
string(REPLACE "," ";" COMPONENTS "${COMPONENTS}")
function(run)
  execute_process(COMMAND ${ARGV} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGV}")
  endif()
endfunction()
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${WORK_DIR}/prefix)
string(REPLACE ";" "," expect "${COMPONENTS}")
run(${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR}/build -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix
    -DCMAKE_BUILD_TYPE=Release -DC2F_EXPECT_COMPONENTS=${expect})
# the installed package's programs (consumer_core, the same main.cpp as consumer, is built in step 3)
set(targets consumer)
if("pcl" IN_LIST COMPONENTS)
  list(APPEND targets consumer_pcl)
endif()
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build --parallel 2 --target ${targets})
run(${WORK_DIR}/build/consumer)

if("pcl" IN_LIST COMPONENTS)
  if(NOT EXISTS "${SCENE}")
    message(STATUS "consumer_pcl built; its comparison with c2f recognize skipped: no scene (../shared/data absent?)")
  else()
    set(w ${WORK_DIR}/pcl)
    file(MAKE_DIRECTORY ${w}/models)
    file(COPY ${MODELS} DESTINATION ${w}/models)  # a scratch folder of model files (outside the tree)
    get_filename_component(scene_name ${SCENE} NAME)
    run(${TOOL} train --models ${w}/models --out ${w}/db.c2f)
    run(${TOOL} recognize --db ${w}/db.c2f --scene ${SCENE} --out ${w}/tool.json)
    run(${WORK_DIR}/build/consumer_pcl ${w}/models ${SCENE} ${w}/consumer.json)
    file(READ ${w}/tool.json tool)
    file(READ ${w}/consumer.json consumer)
    if(NOT tool STREQUAL consumer)
      message(FATAL_ERROR "the consumer's detections differ from c2f recognize's:\n--- c2f recognize:\n${tool}\n"
                          "--- consumer_pcl:\n${consumer}")
    endif()
    string(JSON n LENGTH "${tool}" detections)
    if(n EQUAL 0)
      message(FATAL_ERROR "c2f recognize and the consumer agree, but on no detection:\n${tool}")
    endif()
    message(STATUS "consumer_pcl: the same ${n} detection(s) as c2f recognize")
  endif()
endif()

run(${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR}/build_tree -Dc2f_DIR=${BUILD_DIR} -DCMAKE_BUILD_TYPE=Release
    -DC2F_EXPECT_COMPONENTS=${expect})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build_tree --target consumer_core)
run(${WORK_DIR}/build_tree/consumer_core)
