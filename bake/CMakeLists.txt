# The offline bake service (METHOD.md sections 1 and 3): per-vertex hemisphere distance maps (traced
# in the maps' own directions; why no cube map: NOTES.md, issue 5), PCA by power iteration,
# visibility, a versioned bake file and its cache.
#
# The bake file on its own (sgb_core and fmt only): its tests fork, and a test binary without the
# threads that OpenImageIO and TBB start forks cleanly.
add_library(sgb_bake_file STATIC bake_file.cpp)
target_include_directories(sgb_bake_file PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sgb_bake_file PUBLIC sgb_core PRIVATE fmt::fmt)

add_library(sgb_bake STATIC
  bake_service.cpp
  cpu_bake.cpp
  device_bake.cpp
  device_pca.cpp
  device_visibility.cpp
  pca.cpp
  visibility.cpp)
target_include_directories(sgb_bake PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sgb_bake PUBLIC sgb_bake_file sgb_engine PRIVATE fmt::fmt embree)
