# The offline bake service (METHOD.md sections 1 and 3): per-vertex hemisphere distance maps (traced
# in the maps' own directions; why no cube map: NOTES.md, issue 5), PCA by power iteration,
# visibility, a versioned bake file and its cache.
add_library(sgb_bake STATIC
  bake_file.cpp
  bake_service.cpp
  cpu_bake.cpp
  device_bake.cpp
  device_pca.cpp
  pca.cpp
  visibility.cpp)
target_include_directories(sgb_bake PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sgb_bake PUBLIC sgb_engine PRIVATE fmt::fmt embree)
