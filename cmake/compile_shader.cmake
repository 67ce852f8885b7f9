# Compiles one GLSL shader and validates the SPIR-V; on any failure the output is removed so that
# the next build tries again instead of embedding an unvalidated module.
execute_process(
  COMMAND ${GLSLANG} --target-env vulkan1.3 --quiet -I${INCLUDE_DIR} --depfile ${DEPFILE} -o ${OUTPUT} ${INPUT}
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  file(REMOVE ${OUTPUT})
  message(FATAL_ERROR "glslangValidator failed on ${INPUT}")
endif()
execute_process(COMMAND ${SPIRV_VAL} --target-env vulkan1.3 ${OUTPUT} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  file(REMOVE ${OUTPUT})
  message(FATAL_ERROR "spirv-val rejected ${OUTPUT} (from ${INPUT})")
endif()
