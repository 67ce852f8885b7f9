#pragma once
// The render graph: every frame and every bake step is a set of compute (and copy) passes that
// declare what they read and write; the graph orders them, culls what no exported output needs,
// assigns transient resources to physical slots (aliasing those whose lifetimes do not overlap)
// and derives every barrier. Passes never emit barriers themselves: a pass that needs a barrier
// inside itself is two passes.
//
// Three phases, after Frostbite's FrameGraph (O'Donnell, GDC 2017):
//   1. setup   - add_pass() runs the pass's setup function at once; it only declares (create,
//                read, write) and returns the execute function;
//   2. compile - compile() checks everything (collecting every problem before it throws),
//                culls, orders, computes lifetimes, physical slots and barriers;
//   3. execute - GraphExecutor (engine/graph/graph_executor.h) creates the physical Vulkan
//                resources and records each live pass between its barriers and timestamps.
//
// Handles are versioned: writing a resource returns a handle to its next version; reading a
// version makes the reader depend on that version's writer. This module has no Vulkan device
// dependency, so ordering, culling and barrier placement are unit-tested without a device.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/error.h"

namespace sgb::graph {

class PassContext;  // defined by the executor; passes use it only in their execute function
using ExecuteFn = std::function<void(PassContext&)>;

// Access kinds, as bit flags so that barriers can carry sets of them.
enum class Access : uint32_t {
  None = 0,
  StorageRead = 1u << 0,   // compute shader, storage buffer / storage image load
  StorageWrite = 1u << 1,  // compute shader, storage buffer / storage image store
  UniformRead = 1u << 2,   // compute shader, uniform buffer
  SampledRead = 1u << 3,   // compute shader, sampled image
  TransferRead = 1u << 4,  // copy source
  TransferWrite = 1u << 5, // copy destination
  HostRead = 1u << 6,      // host reads after the graph ran (readback); only as an export access
  HostWrite = 1u << 7,     // host wrote before the graph ran; only as an import access
  StorageReadWrite = StorageRead | StorageWrite,
};
constexpr Access operator|(Access a, Access b) {
  return static_cast<Access>(static_cast<uint32_t>(a) | static_cast<uint32_t>(b));
}
constexpr Access operator&(Access a, Access b) {
  return static_cast<Access>(static_cast<uint32_t>(a) & static_cast<uint32_t>(b));
}
constexpr Access& operator|=(Access& a, Access b) { return a = a | b; }
constexpr bool any(Access a) { return a != Access::None; }
constexpr Access kWriteAccesses = Access::StorageWrite | Access::TransferWrite | Access::HostWrite;
constexpr Access kReadAccesses = Access::StorageRead | Access::UniformRead | Access::SampledRead |
                                 Access::TransferRead | Access::HostRead;
constexpr bool has_write(Access a) { return any(a & kWriteAccesses); }
constexpr bool has_read(Access a) { return any(a & kReadAccesses); }
// "storage-read|transfer-write", for dumps and messages.
std::string to_string(Access a);

// Image layouts the graph chooses per access: copies use the transfer layouts, everything else
// GENERAL (storage images must be GENERAL). Undefined: contents not wanted.
enum class ImageLayout : uint8_t { Undefined, General, TransferSrc, TransferDst };
const char* to_string(ImageLayout layout);
ImageLayout layout_for(Access access);

enum class ImageFormat : uint32_t { RGBA32F, RGBA16F, RG32F, R32F, R32UI, RGBA8, RGBA32UI };
const char* to_string(ImageFormat f);
uint32_t bytes_per_texel(ImageFormat f);

struct BufferDesc {
  uint64_t size_bytes = 0;
  bool host_visible = false;  // readback/upload staging: mapped memory the host can read/write
  bool operator==(const BufferDesc&) const = default;
};

struct ImageDesc {
  uint32_t width = 0;
  uint32_t height = 0;
  ImageFormat format = ImageFormat::RGBA32F;
  bool operator==(const ImageDesc&) const = default;
};

enum class ResourceKind : uint8_t { Buffer, Image };

// A versioned handle. graph_id ties it to the Graph that made it (a handle from another graph or
// from before Graph::reset() is stale); version 0 is the state before any pass wrote it
// (imported contents, or nothing for a transient resource).
struct BufferHandle {
  uint32_t graph_id = 0;
  uint32_t index = UINT32_MAX;
  uint32_t version = 0;
  bool valid() const { return index != UINT32_MAX; }
};
struct ImageHandle {
  uint32_t graph_id = 0;
  uint32_t index = UINT32_MAX;
  uint32_t version = 0;
  bool valid() const { return index != UINT32_MAX; }
};

// Opaque payload for imported resources: the executor stores its physical resource here. The
// graph itself only copies the pointer around.
struct ImportedPhysical;

// Declares the resources of one pass. Only usable inside the setup function given to add_pass().
class PassBuilder {
 public:
  // A new transient resource, version 0 (no contents): it must be written before it is read.
  BufferHandle create(std::string name, const BufferDesc& desc);
  ImageHandle create(std::string name, const ImageDesc& desc);

  // Reads the given version. `access` must be a read access.
  BufferHandle read(BufferHandle h, Access access = Access::StorageRead);
  ImageHandle read(ImageHandle h, Access access = Access::StorageRead);

  // Writes the resource starting from version h.version and returns the handle of the next
  // version. `access` must contain a write (StorageReadWrite for read-modify-write). Contents
  // of earlier versions are kept where the pass does not overwrite them, so the writer of the
  // next version depends on the writer of this one. Writing a version that another pass has
  // already written is a write-write conflict.
  BufferHandle write(BufferHandle h, Access access = Access::StorageWrite);
  ImageHandle write(ImageHandle h, Access access = Access::StorageWrite);

 private:
  friend class Graph;
  PassBuilder(class Graph& graph, uint32_t pass) : graph_(graph), pass_(pass) {}
  Graph& graph_;
  uint32_t pass_;
};

// One access of one pass to one resource version (as declared).
struct AccessDecl {
  ResourceKind kind = ResourceKind::Buffer;
  uint32_t resource = 0;  // index into Graph::resources()
  uint32_t version = 0;   // version read, or version the write started from
  Access access = Access::None;
};

struct ResourceInfo {
  std::string name;
  ResourceKind kind = ResourceKind::Buffer;
  BufferDesc buffer;  // valid when kind == Buffer
  ImageDesc image;    // valid when kind == Image
  bool imported = false;
  Access import_access = Access::None;     // how the imported contents were last accessed
  ImportedPhysical* physical = nullptr;    // executor payload for imported resources
  uint32_t latest_version = 0;             // highest version declared so far
  std::vector<uint32_t> writer_of_version; // [v] = pass that produced version v (v >= 1)
  bool exported = false;
  uint32_t export_version = 0;
  Access export_access = Access::None;     // the access the outside world makes after the graph
};

struct PassInfo {
  std::string name;
  std::vector<AccessDecl> accesses;
  ExecuteFn execute;
};

// A barrier the executor emits before a pass (or after the last one, for exports).
// src is the set of earlier accesses it waits for (None on first use); dst the accesses that
// follow. memory == false means an execution dependency only (write-after-read).
// discard == true: an image whose earlier contents are not needed (first use, or a new
// occupant of an aliased slot): old_layout is Undefined. For images, old_layout/new_layout give
// the transition (equal when there is none); a layout change alone also makes a barrier.
struct Barrier {
  ResourceKind kind = ResourceKind::Buffer;
  uint32_t resource = 0;  // logical resource index
  int32_t physical = -1;  // physical slot, -1 for imported resources
  Access src = Access::None;
  Access dst = Access::None;
  bool memory = false;
  bool discard = false;
  ImageLayout old_layout = ImageLayout::Undefined;  // images only
  ImageLayout new_layout = ImageLayout::Undefined;  // images only
};

struct CompiledPass {
  uint32_t pass = 0;              // index into Graph::passes()
  std::vector<Barrier> barriers;  // emitted before the pass, at most one per resource
};

// A physical slot for transient resources: the executor creates one Vulkan object per slot;
// logical resources with equal descriptions and disjoint lifetimes share it.
struct PhysicalSlot {
  ResourceKind kind = ResourceKind::Buffer;
  BufferDesc buffer;
  ImageDesc image;
  Access usage = Access::None;         // union of every access any occupant makes
  std::vector<uint32_t> occupants;     // logical resources, in order of use
};

struct Lifetime {
  int32_t first = -1;  // index into CompiledGraph::order of the first live pass using it
  int32_t last = -1;   // ... and of the last one (order.size() when exported)
};

struct CompiledGraph {
  std::vector<CompiledPass> order;      // live passes in execution order
  std::vector<uint32_t> culled;         // passes that contribute to no export, declaration order
  std::vector<Barrier> final_barriers;  // after the last pass: to each export's access
  std::vector<PhysicalSlot> slots;
  std::vector<int32_t> slot_of;         // per logical resource: slot, -1 imported or unused
  std::vector<Lifetime> lifetimes;      // per logical resource (-1/-1 when unused)
};

// Compile-time problems, all of them: message() lists every one, each naming pass and resource.
class GraphError : public Error {
 public:
  explicit GraphError(std::vector<std::string> problems);
  const std::vector<std::string>& problems() const { return problems_; }

 private:
  std::vector<std::string> problems_;
};

class Graph {
 public:
  Graph();

  // Runs `setup` at once with a builder for the new pass; the function it returns is called at
  // execution time if the pass survives culling. Pass names are unique kebab-case strings.
  void add_pass(std::string name, const std::function<ExecuteFn(PassBuilder&)>& setup);

  // Resources made outside the graph (persistent buffers, uploaded data, readback targets).
  // Version 0 holds their contents; `last_access` is how they were accessed before this graph.
  BufferHandle import(std::string name, const BufferDesc& desc, ImportedPhysical* physical,
                      Access last_access = Access::None);
  ImageHandle import(std::string name, const ImageDesc& desc, ImportedPhysical* physical,
                     Access last_access = Access::None);

  // Marks a version as an output of the graph (an EXR, a readback, a bake file): culling keeps
  // exactly what exported versions need. `then` is how it is accessed after the graph.
  void export_resource(BufferHandle h, Access then = Access::HostRead);
  void export_resource(ImageHandle h, Access then = Access::StorageRead);

  // Checks, culls, orders, allocates slots and derives barriers. Throws GraphError listing
  // every problem. Calling it again after more passes are added recompiles.
  const CompiledGraph& compile();
  const CompiledGraph& compiled() const;  // throws if compile() has not succeeded

  // Human-readable dumps of the compiled graph (compile() first): passes in order with their
  // accesses and barriers, culled passes, resources with lifetimes and slots.
  std::string dump_text() const;
  std::string dump_graphviz() const;

  // Forgets every pass and resource; handles made before are stale afterwards.
  void reset();

  const std::vector<PassInfo>& passes() const { return passes_; }
  const std::vector<ResourceInfo>& resources() const { return resources_; }
  uint32_t id() const { return id_; }
  // Index of the pass with this name, or -1.
  int32_t find_pass(const std::string& name) const;
  bool is_culled(const std::string& pass_name) const;

 private:
  friend class PassBuilder;
  // Appends a resource; `creator` is the creating pass, or UINT32_MAX for an import. Records a
  // problem for an empty or duplicate name (the resource is still added, so handles stay valid).
  uint32_t add_resource(ResourceInfo info, uint32_t creator);
  // Validates a handle used by pass `pass` (or by an import/export call when pass is UINT32_MAX);
  // records a problem and returns false when stale.
  bool check_handle(ResourceKind kind, uint32_t graph_id, uint32_t index, uint32_t version,
                    uint32_t pass, const char* what);
  uint32_t declare(ResourceKind kind, uint32_t graph_id, uint32_t index, uint32_t version,
                   uint32_t pass, Access access, bool is_write);
  void declare_export(ResourceKind kind, uint32_t graph_id, uint32_t index, uint32_t version,
                      Access then);

  uint32_t id_;
  std::vector<PassInfo> passes_;
  std::vector<ResourceInfo> resources_;
  std::vector<std::string> problems_;  // found while declaring; reported by compile()
  std::vector<uint32_t> created_by_;   // per resource: creating pass, UINT32_MAX when imported
  std::unique_ptr<CompiledGraph> compiled_;
};

}  // namespace sgb::graph
