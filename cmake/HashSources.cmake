# cmake -DOUTPUT=<header> -DNAME=<macro> -DSOURCES="a;b;c" -P HashSources.cmake
# Writes a header defining NAME as the SHA-256 (first 16 hex digits) of the sources' contents, so
# that caches keyed by it (the reference tracer's) go stale whenever the code that made them changes.
set(all "")
foreach(source ${SOURCES})
  file(SHA256 ${source} h)
  string(APPEND all "${h}")
endforeach()
string(SHA256 digest "${all}")
string(SUBSTRING "${digest}" 0 16 digest)
set(text "#pragma once\n#define ${NAME} \"${digest}\"\n")
if(EXISTS ${OUTPUT})
  file(READ ${OUTPUT} old)
endif()
if(NOT "${old}" STREQUAL "${text}")
  file(WRITE ${OUTPUT} "${text}")
endif()
