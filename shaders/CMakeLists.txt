# Every compute shader of the project. Shared layouts live in shared/*.h (GLSL and C++),
# GLSL-only helpers in lib/*.glsl.
sgb_add_shader_library(sgb_shaders
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}
  SOURCES
    env_background.comp
    ray_cast.comp
    gbuffer.comp
    gbuffer_aa.comp
    aa_classify.comp
    aa_accumulate.comp
    aa_scan.comp
    aa_scatter.comp
    tonemap_preview.comp
    bake_maps.comp
    bake_tile_masks.comp
    pca_project.comp
    pca_accumulate.comp
    pca_mean.comp
    pca_gram.comp
    pca_small.comp
    pca_ritz.comp
    pca_residual.comp
    pca_orthonormalise.comp
    bake_visibility.comp
    bake_visibility_small.comp
    sg_stress.comp
    vertex_visibility.comp
    sg_direct.comp
    sun_shadow.comp
    indirect_gather.comp
    indirect_fallback.comp
    indirect_resolve.comp
    indirect_denoise.comp)
target_link_libraries(sgb_shaders PUBLIC glm::glm)
