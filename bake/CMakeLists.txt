# The offline bake service (METHOD.md sections 1 and 3): per-vertex cube-map distance rendering,
# hemisphere extraction and PCA by power iteration, each a compute pass in the render graph,
# with a versioned cache. It arrives with the bake issue; this folder holds its library then.
