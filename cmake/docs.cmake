# The API reference: `cmake --build BUILD --target docs` runs Doxygen over the public headers (the core and every
# adapter; detail/, impl/ and the detail namespaces left out) and writes BUILD/docs/html/index.html, whose main
# page is docs/overview.md. A warning fails the target (the test `docs_without_warnings` builds it).
find_package(Doxygen 1.9.2 QUIET)  # 1.9.2: WARN_IF_INCOMPLETE_DOC
if(NOT DOXYGEN_FOUND)
  message(STATUS "c2f: Doxygen not found: no docs target")
  return()
endif()
set(c2f_doc_inputs ${PROJECT_SOURCE_DIR}/docs/overview.md ${PROJECT_SOURCE_DIR}/include)
file(GLOB c2f_adapter_includes LIST_DIRECTORIES true ${PROJECT_SOURCE_DIR}/adapters/*/include)
list(APPEND c2f_doc_inputs ${c2f_adapter_includes})
set(DOXYGEN_PROJECT_NAME c2f)
set(DOXYGEN_PROJECT_NUMBER ${PROJECT_VERSION})
set(DOXYGEN_PROJECT_BRIEF "${PROJECT_DESCRIPTION}")
set(DOXYGEN_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/docs)
set(DOXYGEN_USE_MDFILE_AS_MAINPAGE ${PROJECT_SOURCE_DIR}/docs/overview.md)
set(DOXYGEN_FILE_PATTERNS *.hpp *.md)
set(DOXYGEN_EXCLUDE_PATTERNS */detail/* */impl/*)
set(DOXYGEN_EXCLUDE_SYMBOLS detail *_detail internal)
set(DOXYGEN_STRIP_FROM_PATH ${PROJECT_SOURCE_DIR}/include ${c2f_adapter_includes})
set(DOXYGEN_STRIP_FROM_INC_PATH ${PROJECT_SOURCE_DIR}/include ${c2f_adapter_includes})
set(DOXYGEN_EXTRACT_ALL YES)
set(DOXYGEN_WARN_IF_UNDOCUMENTED NO)
set(DOXYGEN_WARN_IF_INCOMPLETE_DOC NO)  # the headers document the parameters that need words, not `params`
set(DOXYGEN_WARN_AS_ERROR FAIL_ON_WARNINGS)
set(DOXYGEN_QUIET YES)
set(DOXYGEN_GENERATE_LATEX NO)
set(DOXYGEN_HAVE_DOT NO)  # no graphs: Graphviz's "too many nodes" warnings would fail the target
set(DOXYGEN_MARKDOWN_SUPPORT YES)
set(DOXYGEN_ENABLE_PREPROCESSING YES)
doxygen_add_docs(docs ${c2f_doc_inputs} COMMENT "c2f API reference (Doxygen) -> ${CMAKE_BINARY_DIR}/docs/html")
