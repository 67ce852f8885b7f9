# One executable per user-facing job; all land in build/bin/.
add_library(sgb_tool_common STATIC tool_common.cpp)
target_link_libraries(sgb_tool_common PUBLIC sgb_engine CLI11::CLI11 fmt::fmt nlohmann_json::nlohmann_json)
target_compile_definitions(sgb_tool_common PUBLIC
  SGB_VERSION="${PROJECT_VERSION}"
  SGB_DEFAULT_SCENE="${PROJECT_SOURCE_DIR}/scenes/paper.json")

add_executable(sgb_render render.cpp)
target_link_libraries(sgb_render PRIVATE sgb_tool_common sgb_bake sgb_lighting)
set_target_properties(sgb_render PROPERTIES OUTPUT_NAME render)

add_executable(sgb_time time.cpp)
target_link_libraries(sgb_time PRIVATE sgb_tool_common sgb_bake sgb_lighting)
set_target_properties(sgb_time PROPERTIES OUTPUT_NAME time)

add_executable(sgb_compare compare.cpp)
target_link_libraries(sgb_compare PRIVATE sgb_tool_common)
set_target_properties(sgb_compare PROPERTIES OUTPUT_NAME compare)

# Benchmarks: separate executables that print numbers against a baseline in the same run.
add_executable(sgb_bench_rays bench_rays.cpp)
target_link_libraries(sgb_bench_rays PRIVATE sgb_tool_common)
target_compile_definitions(sgb_bench_rays PRIVATE SGB_SCENES_DIR="${PROJECT_SOURCE_DIR}/scenes")
set_target_properties(sgb_bench_rays PROPERTIES OUTPUT_NAME bench_rays)

add_executable(sgb_reference_tool reference.cpp)
target_link_libraries(sgb_reference_tool PRIVATE sgb_tool_common sgb_reference)
set_target_properties(sgb_reference_tool PROPERTIES OUTPUT_NAME reference)

add_executable(sgb_bench_reference bench_reference.cpp)
target_link_libraries(sgb_bench_reference PRIVATE sgb_tool_common sgb_reference)
set_target_properties(sgb_bench_reference PROPERTIES OUTPUT_NAME bench_reference)

add_executable(sgb_bench_bake bench_bake.cpp)
target_link_libraries(sgb_bench_bake PRIVATE sgb_tool_common sgb_bake)
set_target_properties(sgb_bench_bake PROPERTIES OUTPUT_NAME bench_bake)

add_executable(sgb_bench_pca bench_pca.cpp)
target_link_libraries(sgb_bench_pca PRIVATE sgb_tool_common sgb_bake)
set_target_properties(sgb_bench_pca PROPERTIES OUTPUT_NAME bench_pca)

add_executable(sgb_bench_cube bench_cube.cpp)
target_link_libraries(sgb_bench_cube PRIVATE sgb_tool_common sgb_bake)
set_target_properties(sgb_bench_cube PROPERTIES OUTPUT_NAME bench_cube)

# The bake service's executable (issue 5): bakes ahead of time into the cache that render reads.
add_executable(sgb_bake_tool bake.cpp)
target_link_libraries(sgb_bake_tool PRIVATE sgb_tool_common sgb_bake)
set_target_properties(sgb_bake_tool PROPERTIES OUTPUT_NAME bake)

add_executable(sgb_bench_visibility bench_visibility.cpp)
target_link_libraries(sgb_bench_visibility PRIVATE sgb_tool_common sgb_bake)
set_target_properties(sgb_bench_visibility PROPERTIES OUTPUT_NAME bench_visibility)

# The SG direct pass against the reference (issue 6's checks and per-pass timing).
add_executable(sgb_bench_direct bench_direct.cpp)
target_link_libraries(sgb_bench_direct PRIVATE sgb_tool_common sgb_bake sgb_reference sgb_lighting)
set_target_properties(sgb_bench_direct PROPERTIES OUTPUT_NAME bench_direct)

add_executable(sgb_bench_envfit bench_envfit.cpp)
target_link_libraries(sgb_bench_envfit PRIVATE sgb_tool_common sgb_lighting)
target_compile_definitions(sgb_bench_envfit PRIVATE SGB_SCENES_DIR="${PROJECT_SOURCE_DIR}/scenes")
set_target_properties(sgb_bench_envfit PROPERTIES OUTPUT_NAME bench_envfit)

# The time-vs-error benchmark (issue 8): the renderer's settings swept against the reference's curve.
add_executable(sgb_bench bench.cpp)
target_link_libraries(sgb_bench PRIVATE sgb_tool_common sgb_bake sgb_reference sgb_lighting)
set_target_properties(sgb_bench PROPERTIES OUTPUT_NAME bench)
