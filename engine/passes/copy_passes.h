#pragma once
// Copy passes: uploads from host-visible staging buffers and readbacks into host-visible
// buffers that the graph exports (the readback is the sink that keeps its producers alive).
#include <string>

#include "graph/render_graph.h"

namespace sgb::passes {

// Copies `staging` (host-written, imported with Access::HostWrite) into `target`; returns the
// target's next version.
graph::BufferHandle add_upload_pass(graph::Graph& graph, const std::string& name, graph::BufferHandle staging,
                                    graph::BufferHandle target);

// Copies `staging` into a new device-local transient buffer `target_name` of the same size (data
// that lives for one graph, such as a batch of rays); returns it.
graph::BufferHandle add_upload_pass(graph::Graph& graph, const std::string& name, graph::BufferHandle staging,
                                    const std::string& target_name);

// Copies a whole image into a new host-visible buffer "<name>-buffer", tightly packed rows, and
// exports it for host reading (GraphExecutor::mapped after execute).
graph::BufferHandle add_image_readback_pass(graph::Graph& graph, const std::string& name, graph::ImageHandle image);

// Copies a whole buffer (or its first `first_bytes` bytes, when not 0) into a new host-visible
// buffer "<name>-buffer" and exports it.
graph::BufferHandle add_buffer_readback_pass(graph::Graph& graph, const std::string& name, graph::BufferHandle buffer,
                                             uint64_t first_bytes = 0);

}  // namespace sgb::passes
