# Runs CMD (a list) and requires exit code EXIT and standard error matching REGEX, within 20 s: the tool's
# answer to one kind of bad input. WORK: a scratch folder, made empty first.
if(WORK)
  file(REMOVE_RECURSE ${WORK})
  file(MAKE_DIRECTORY ${WORK})
endif()
execute_process(COMMAND ${CMD} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 20
                WORKING_DIRECTORY ${WORK})
if(NOT rc STREQUAL EXIT)
  message(FATAL_ERROR "expected exit ${EXIT}, got '${rc}'\nstderr: ${err}\nstdout: ${out}")
endif()
if(NOT err MATCHES "${REGEX}")
  message(FATAL_ERROR "stderr does not match '${REGEX}':\n${err}")
endif()
message(STATUS "exit ${rc}: ${err}")
