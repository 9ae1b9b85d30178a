# c2f train --index hnsw stores the graph index in the database: the same bytes trained on 1 and on 2 threads.
# c2f recognize loads it by default and says so; its detections on 2 threads are those of the exact index on 1
# (the milk database is small enough for the graph's search to see every row).
# TOOL: the c2f binary; MODEL, SCENE: the milk files; WORK: a scratch folder, made empty first.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
function(run)
  execute_process(COMMAND ${TOOL} ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err
                  WORKING_DIRECTORY ${WORK})
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "c2f ${ARGN}: exit ${rc}\n${err}")
  endif()
  set(err "${err}" PARENT_SCOPE)
endfunction()
function(require_same a b why)
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/${a} ${WORK}/${b} RESULT_VARIABLE diff)
  if(NOT diff EQUAL 0)
    message(FATAL_ERROR "${a} and ${b} differ: ${why}")
  endif()
endfunction()

run(train --models ${MODEL} --out t1.c2f --index hnsw --threads 1)
if(NOT err MATCHES "graph index of the primary descriptors: [0-9]+ rows")
  message(FATAL_ERROR "train --index hnsw did not store a graph:\n${err}")
endif()
run(train --models ${MODEL} --out t2.c2f --index hnsw --threads 2)
require_same(t1.c2f t2.c2f "the database depends on the number of threads")

# (two runs, not four: each is slow under the sanitizers) the graph on 2 threads, the exact index on 1
run(recognize --db t1.c2f --scene ${SCENE} --out graph.json --threads 2)
if(NOT err MATCHES "descriptor index: hnsw \\(stored\\)")
  message(FATAL_ERROR "recognize did not use the stored graph:\n${err}")
endif()
run(recognize --db t1.c2f --scene ${SCENE} --out exact.json --index brute_force --threads 1)
if(NOT err MATCHES "descriptor index: brute_force")
  message(FATAL_ERROR "--index brute_force was not used:\n${err}")
endif()
require_same(graph.json exact.json "the stored graph on 2 threads and the exact index on 1 give other detections")
file(READ ${WORK}/graph.json detections)
if(NOT detections MATCHES "milk_model")
  message(FATAL_ERROR "no milk detected:\n${detections}")
endif()
message(STATUS "the stored graph: the same database on 1 and 2 threads, the detections of the exact index")
