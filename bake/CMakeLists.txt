# The offline bake service (METHOD.md sections 1 and 3): per-vertex cube-map distance rendering,
# hemisphere extraction and PCA by power iteration, with a versioned bake file and cache.
add_library(sgb_bake STATIC
  bake_file.cpp
  bake_service.cpp
  cpu_bake.cpp
  device_bake.cpp
  pca.cpp)
target_include_directories(sgb_bake PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sgb_bake PUBLIC sgb_engine PRIVATE fmt::fmt embree)
