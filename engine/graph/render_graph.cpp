#include "graph/render_graph.h"

#include <algorithm>
#include <atomic>
#include <functional>
#include <queue>
#include <set>
#include <sstream>
#include <utility>

namespace sgb::graph {
namespace {

constexpr uint32_t kNoPass = UINT32_MAX;
constexpr uint32_t kNoResource = UINT32_MAX;

// Graph ids start at 1 so that a default-constructed handle (graph_id 0) is never mistaken for
// one of a live graph. reset() draws a new id, which is what makes older handles stale.
std::atomic<uint32_t> g_next_graph_id{1};

uint32_t bits(Access a) { return static_cast<uint32_t>(a); }
Access without(Access a, Access b) { return static_cast<Access>(bits(a) & ~bits(b)); }
constexpr Access kHostAccesses = Access::HostRead | Access::HostWrite;

const char* kind_name(ResourceKind kind) {
  return kind == ResourceKind::Buffer ? "buffer" : "image";
}

std::string pass_label(const std::vector<PassInfo>& passes, uint32_t pass) {
  const std::string& name = passes[pass].name;
  if (name.empty()) return "pass #" + std::to_string(pass) + " (unnamed)";
  return "pass \"" + name + "\"";
}

std::string pass_name(const std::vector<PassInfo>& passes, uint32_t pass) {
  const std::string& name = passes[pass].name;
  if (!name.empty()) return name;
  // Appending rather than `"#" + std::to_string(...)`: GCC 12 at -O3 reports a false
  // -Wrestrict on that form (GCC bug 105651).
  std::string numbered = "#";
  numbered += std::to_string(pass);
  return numbered;
}

std::string quoted(const std::string& s) {
  std::string out = "\"";
  out += s;
  out += '"';
  return out;
}

std::string resource_label(const ResourceInfo& r) {
  return std::string(kind_name(r.kind)) + " \"" + r.name + "\"";
}

std::string version_label(const ResourceInfo& r, uint32_t version) {
  return resource_label(r) + "@" + std::to_string(version);
}

uint32_t writer_of(const ResourceInfo& r, uint32_t version) {
  if (version == 0 || version >= r.writer_of_version.size()) return kNoPass;
  return r.writer_of_version[version];
}

// ---------------------------------------------------------------------------------------------
// Hazard tracking for barriers. One state per physical slot (transients) or per imported resource.
struct Hazard {
  Access last_write = Access::None;         // write accesses of the last writing pass
  Access reads_since_write = Access::None;  // read accesses of passes after it
  Access visible_to = Access::None;         // read accesses the last write was made visible to
  ImageLayout layout = ImageLayout::Undefined;  // images: the layout the last barrier left
};

// The earlier accesses that an access `a` must wait for; None when no barrier is needed.
Access needed_src(const Hazard& h, Access a) {
  const Access reads = a & kReadAccesses;
  const Access writes = a & kWriteAccesses;
  Access src = Access::None;
  // Read-after-write: wait for the write unless an earlier barrier already made it visible to
  // this kind of read. Write-after-write: wait for the write, unless reads came in between:
  // their barrier already made the write available, so waiting for the reads (below) chains it.
  const bool new_read = any(without(reads, h.visible_to));
  if (any(h.last_write) && (new_read || (any(writes) && !any(h.reads_since_write)))) {
    src |= h.last_write;
  }
  // Write-after-read: the reads must finish before the storage is overwritten.
  if (any(writes)) src |= h.reads_since_write;
  return src;
}

void apply(Hazard& h, Access a) {
  if (has_write(a)) {
    // The pass's own reads happen before or alongside its writes with no barrier in between, so
    // nothing later has seen this write yet: a later read of the same kind still needs a barrier.
    h.last_write = a & kWriteAccesses;
    h.reads_since_write = Access::None;
    h.visible_to = Access::None;
  } else {
    h.reads_since_write |= a & kReadAccesses;
    h.visible_to |= a & kReadAccesses;
  }
}

Hazard imported_initial_state(Access import_access) {
  Hazard h;
  // The executor leaves an imported image in the layout of its last access (the export's
  // access when it was exported), so that is where the next graph finds it.
  h.layout = import_access == Access::None ? ImageLayout::Undefined : layout_for(import_access);
  if (has_write(import_access)) {
    h.last_write = import_access & kWriteAccesses;
  } else {
    h.reads_since_write = import_access & kReadAccesses;
  }
  return h;
}

// ---------------------------------------------------------------------------------------------
// Why one pass must run before another; kept to explain cycles.
struct Edge {
  enum class Kind { ReadAfterWrite, WriteAfterWrite, WriteAfterRead };
  uint32_t to = 0;
  Kind kind = Kind::ReadAfterWrite;
  uint32_t resource = 0;
  uint32_t version = 0;  // the version read (or written over)
};

struct ReadUse {
  uint32_t resource = 0;
  uint32_t version = 0;
};

class Compiler {
 public:
  Compiler(const std::vector<PassInfo>& passes, const std::vector<ResourceInfo>& resources,
           std::vector<std::string>& problems)
      : passes_(passes), resources_(resources), problems_(problems) {}

  // The compile recipe. Problems are appended; the result is meaningful only when none were.
  CompiledGraph run() {
    // 1. Who reads and writes which version, and each pass's combined access per resource.
    gather_uses();
    // 2. Reads of versions nobody wrote, exports that cannot work.
    check_reads();
    check_exports();
    // 3. Dependencies between all passes (culled ones too: a cycle is a bug wherever it is).
    build_edges();
    report_cycles();
    // 4. Keep what the exports need; an export must not be overwritten by a live later writer.
    cull();
    check_overwritten_exports();
    if (!problems_.empty()) return {};
    // 5. Order, lifetimes, physical slots and barriers of the live passes.
    order();
    compute_lifetimes();
    assign_slots();
    derive_barriers();
    return std::move(out_);
  }

 private:
  void gather_uses() {
    const size_t n = passes_.size();
    readers_.resize(resources_.size());
    for (size_t r = 0; r < resources_.size(); ++r) {
      readers_[r].resize(resources_[r].latest_version + 1);
    }
    reads_of_pass_.resize(n);
    writes_of_pass_.resize(n);
    combined_.resize(n);
    for (uint32_t p = 0; p < n; ++p) {
      for (const AccessDecl& d : passes_[p].accesses) {
        auto it = std::find_if(combined_[p].begin(), combined_[p].end(),
                               [&](const auto& c) { return c.first == d.resource; });
        if (it == combined_[p].end()) {
          combined_[p].emplace_back(d.resource, d.access);
        } else {
          it->second |= d.access;
        }
        if (has_write(d.access)) continue;  // writes come from writer_of_version below
        auto& readers = readers_[d.resource][d.version];
        if (std::find(readers.begin(), readers.end(), p) == readers.end()) {
          readers.push_back(p);
          reads_of_pass_[p].push_back({d.resource, d.version});
        }
      }
    }
    // writer_of_version is the authority on writes: it also holds the writes whose access was
    // rejected at declaration, so that the rest of the graph is checked without follow-on noise.
    for (uint32_t r = 0; r < resources_.size(); ++r) {
      const ResourceInfo& info = resources_[r];
      for (uint32_t v = 1; v < info.writer_of_version.size(); ++v) {
        const uint32_t w = info.writer_of_version[v];
        if (w != kNoPass) writes_of_pass_[w].push_back({r, v - 1});
      }
    }
  }

  void check_reads() {
    for (uint32_t p = 0; p < passes_.size(); ++p) {
      for (const ReadUse& u : reads_of_pass_[p]) {
        const ResourceInfo& r = resources_[u.resource];
        if (u.version == 0 && !r.imported) {
          problems_.push_back(
              pass_label(passes_, p) + " reads " + version_label(r, 0) +
              ", which no pass writes: a transient resource has no contents until a pass "
              "writes it; write it in an earlier pass and read the handle write() returns, or "
              "import it");
        } else if (u.version > 0 && writer_of(r, u.version) == kNoPass) {
          problems_.push_back(pass_label(passes_, p) + " reads " + version_label(r, u.version) +
                              ", which no pass writes; read a version that a pass produced");
        }
      }
    }
  }

  void check_exports() {
    for (const ResourceInfo& r : resources_) {
      if (!r.exported) continue;
      if (!r.imported && r.export_version == 0) {
        problems_.push_back("export of " + version_label(r, 0) +
                            ": a transient resource has no contents before a pass writes it; "
                            "export the handle returned by the pass that writes it");
      }
      if (!r.imported && r.kind == ResourceKind::Buffer && any(r.export_access & Access::HostRead) &&
          !r.buffer.host_visible) {
        problems_.push_back(
            "export of " + version_label(r, r.export_version) +
            " as host-read: the buffer is not host_visible, so the host cannot map it; create it "
            "with BufferDesc::host_visible = true, or copy it into a host-visible buffer in a "
            "transfer pass and export that one");
      }
    }
  }

  void add_edge(uint32_t from, uint32_t to, Edge::Kind kind, uint32_t resource, uint32_t version) {
    if (from == to) return;  // accesses within one pass need no ordering
    if (!edge_set_.insert({from, to}).second) return;
    out_edges_[from].push_back({to, kind, resource, version});
  }

  void build_edges() {
    out_edges_.assign(passes_.size(), {});
    for (uint32_t r = 0; r < resources_.size(); ++r) {
      const ResourceInfo& info = resources_[r];
      for (uint32_t v = 0; v <= info.latest_version; ++v) {
        const uint32_t writer = writer_of(info, v);
        const uint32_t next_writer = writer_of(info, v + 1);
        for (uint32_t reader : readers_[r][v]) {
          if (writer != kNoPass) add_edge(writer, reader, Edge::Kind::ReadAfterWrite, r, v);
          // Versions share storage, so a reader of v must finish before v+1 is written.
          if (next_writer != kNoPass) add_edge(reader, next_writer, Edge::Kind::WriteAfterRead, r, v);
        }
        // Writes keep what they do not overwrite, so v+1 is built on top of v.
        if (writer != kNoPass && next_writer != kNoPass) {
          add_edge(writer, next_writer, Edge::Kind::WriteAfterWrite, r, v);
        }
      }
    }
  }

  std::string explain(uint32_t from, const Edge& e) const {
    const ResourceInfo& r = resources_[e.resource];
    const std::string a = quoted(pass_name(passes_, from));
    const std::string b = quoted(pass_name(passes_, e.to));
    switch (e.kind) {
      case Edge::Kind::ReadAfterWrite:
        return b + " reads " + version_label(r, e.version) + ", which " + a + " writes";
      case Edge::Kind::WriteAfterWrite:
        return b + " writes " + resource_label(r) + " over @" + std::to_string(e.version) +
               ", which " + a + " writes";
      case Edge::Kind::WriteAfterRead:
        return a + " reads " + version_label(r, e.version) + " before " + b + " writes over it";
    }
    return {};
  }

  // Reports one cycle per strongly connected group of passes, naming the passes along it and
  // the resource behind each step.
  void report_cycles() {
    const size_t n = passes_.size();
    std::vector<std::vector<uint32_t>> in_edges(n);
    for (uint32_t p = 0; p < n; ++p) {
      for (const Edge& e : out_edges_[p]) in_edges[e.to].push_back(p);
    }
    std::vector<bool> reported(n, false);
    for (uint32_t s = 0; s < n; ++s) {
      if (reported[s]) continue;
      // Breadth-first from s: the shortest path that comes back to s is the cycle to show.
      std::vector<uint32_t> parent(n, kNoPass);
      std::vector<const Edge*> via(n, nullptr);
      std::vector<bool> seen(n, false);
      std::queue<uint32_t> queue;
      queue.push(s);
      seen[s] = true;
      uint32_t closing = kNoPass;
      const Edge* closing_edge = nullptr;
      while (!queue.empty() && closing == kNoPass) {
        const uint32_t u = queue.front();
        queue.pop();
        for (const Edge& e : out_edges_[u]) {
          if (e.to == s) {
            closing = u;
            closing_edge = &e;
            break;
          }
          if (!seen[e.to]) {
            seen[e.to] = true;
            parent[e.to] = u;
            via[e.to] = &e;
            queue.push(e.to);
          }
        }
      }
      if (closing == kNoPass) continue;
      std::vector<uint32_t> path;  // s ... closing
      std::vector<const Edge*> steps;
      for (uint32_t u = closing; u != s; u = parent[u]) {
        path.push_back(u);
        steps.push_back(via[u]);
      }
      path.push_back(s);
      std::reverse(path.begin(), path.end());
      std::reverse(steps.begin(), steps.end());
      steps.push_back(closing_edge);

      std::string names;
      std::string reasons;
      for (size_t i = 0; i < path.size(); ++i) {
        names += pass_name(passes_, path[i]) + " -> ";
        if (i > 0) reasons += "; ";
        reasons += explain(path[i], *steps[i]);
      }
      names += pass_name(passes_, s);
      problems_.push_back(
          "cycle: " + names + " (" + reasons +
          "): no order satisfies every dependency; read the version a pass needs before another "
          "pass writes over it, or give the later write a resource of its own");

      // Everything on a cycle with s is part of this report: reachable from s and reaching s.
      std::vector<bool> reaches(n, false);
      std::vector<uint32_t> stack{s};
      reaches[s] = true;
      while (!stack.empty()) {
        const uint32_t u = stack.back();
        stack.pop_back();
        for (uint32_t pred : in_edges[u]) {
          if (!reaches[pred]) {
            reaches[pred] = true;
            stack.push_back(pred);
          }
        }
      }
      for (uint32_t u = 0; u < n; ++u) {
        if (seen[u] && reaches[u]) reported[u] = true;
      }
    }
  }

  void cull() {
    live_.assign(passes_.size(), false);
    std::vector<std::vector<bool>> needed(resources_.size());
    for (size_t r = 0; r < resources_.size(); ++r) {
      needed[r].assign(resources_[r].latest_version + 1, false);
    }
    std::vector<ReadUse> stack;
    for (uint32_t r = 0; r < resources_.size(); ++r) {
      if (resources_[r].exported) stack.push_back({r, resources_[r].export_version});
    }
    while (!stack.empty()) {
      const ReadUse u = stack.back();
      stack.pop_back();
      if (needed[u.resource][u.version]) continue;
      needed[u.resource][u.version] = true;
      // Version 0 is imported contents (or nothing, which check_reads reports).
      const uint32_t w = writer_of(resources_[u.resource], u.version);
      if (w == kNoPass || live_[w]) continue;
      live_[w] = true;
      for (const ReadUse& read : reads_of_pass_[w]) stack.push_back(read);
      // A write keeps what it does not overwrite, so the version it starts from is needed too.
      for (const ReadUse& from : writes_of_pass_[w]) stack.push_back(from);
    }
    for (uint32_t p = 0; p < passes_.size(); ++p) {
      if (!live_[p]) out_.culled.push_back(p);
    }
  }

  void check_overwritten_exports() {
    for (const ResourceInfo& r : resources_) {
      if (!r.exported) continue;
      for (uint32_t v = r.export_version + 1; v <= r.latest_version; ++v) {
        const uint32_t w = writer_of(r, v);
        if (w == kNoPass || !live_[w]) continue;
        problems_.push_back(
            "export of " + version_label(r, r.export_version) + ": live " +
            pass_label(passes_, w) + " writes it again (@" + std::to_string(v) +
            "), and versions share storage, so the exported contents would be overwritten; "
            "export the latest version (@" + std::to_string(r.latest_version) + ") or let " +
            pass_label(passes_, w) + " write a resource of its own");
        break;
      }
    }
  }

  // Kahn's algorithm with a min-heap: among passes whose dependencies are done, the one declared
  // first runs first, so the order is stable and reads like the declarations.
  void order() {
    const size_t n = passes_.size();
    std::vector<uint32_t> in_degree(n, 0);
    for (uint32_t p = 0; p < n; ++p) {
      if (!live_[p]) continue;
      for (const Edge& e : out_edges_[p]) {
        if (live_[e.to]) ++in_degree[e.to];
      }
    }
    std::priority_queue<uint32_t, std::vector<uint32_t>, std::greater<>> ready;
    for (uint32_t p = 0; p < n; ++p) {
      if (live_[p] && in_degree[p] == 0) ready.push(p);
    }
    while (!ready.empty()) {
      const uint32_t p = ready.top();
      ready.pop();
      out_.order.push_back(CompiledPass{p, {}});
      for (const Edge& e : out_edges_[p]) {
        if (live_[e.to] && --in_degree[e.to] == 0) ready.push(e.to);
      }
    }
  }

  void compute_lifetimes() {
    out_.lifetimes.assign(resources_.size(), Lifetime{});
    usage_.assign(resources_.size(), Access::None);
    for (size_t i = 0; i < out_.order.size(); ++i) {
      for (const auto& [r, access] : combined_[out_.order[i].pass]) {
        Lifetime& l = out_.lifetimes[r];
        if (l.first < 0) l.first = static_cast<int32_t>(i);
        l.last = static_cast<int32_t>(i);
        usage_[r] |= access;
      }
    }
    // An export is read after the last pass, so its storage must survive to the end.
    for (size_t r = 0; r < resources_.size(); ++r) {
      if (!resources_[r].exported || out_.lifetimes[r].first < 0) continue;
      out_.lifetimes[r].last = static_cast<int32_t>(out_.order.size());
      usage_[r] |= resources_[r].export_access;
    }
  }

  static bool same_desc(const PhysicalSlot& slot, const ResourceInfo& r) {
    if (slot.kind != r.kind) return false;
    return r.kind == ResourceKind::Buffer ? slot.buffer == r.buffer : slot.image == r.image;
  }

  // Transients, in order of first use, move into the first slot with an identical description
  // whose last occupant is dead by then; otherwise they get a new slot.
  void assign_slots() {
    out_.slot_of.assign(resources_.size(), -1);
    std::vector<uint32_t> transients;
    for (uint32_t r = 0; r < resources_.size(); ++r) {
      if (!resources_[r].imported && out_.lifetimes[r].first >= 0) transients.push_back(r);
    }
    std::stable_sort(transients.begin(), transients.end(), [&](uint32_t a, uint32_t b) {
      return out_.lifetimes[a].first < out_.lifetimes[b].first;
    });
    for (uint32_t r : transients) {
      const ResourceInfo& info = resources_[r];
      int32_t chosen = -1;
      for (size_t s = 0; s < out_.slots.size(); ++s) {
        const PhysicalSlot& slot = out_.slots[s];
        if (!same_desc(slot, info)) continue;
        // Strictly before: one pass using both would need them at the same time.
        if (out_.lifetimes[slot.occupants.back()].last < out_.lifetimes[r].first) {
          chosen = static_cast<int32_t>(s);
          break;
        }
      }
      if (chosen < 0) {
        PhysicalSlot slot;
        slot.kind = info.kind;
        slot.buffer = info.buffer;
        slot.image = info.image;
        out_.slots.push_back(slot);
        chosen = static_cast<int32_t>(out_.slots.size() - 1);
      }
      PhysicalSlot& slot = out_.slots[static_cast<size_t>(chosen)];
      slot.occupants.push_back(r);
      slot.usage |= usage_[r];
      out_.slot_of[r] = chosen;
    }
  }

  // Images: the layout `access` needs. A change of layout is itself a write to the image, so it
  // waits for every earlier access (the write and the reads since), even between two reads.
  static void transition(Hazard& h, Access access, Barrier& b) {
    const ImageLayout needed = layout_for(access);
    b.old_layout = b.discard ? ImageLayout::Undefined : h.layout;
    b.new_layout = needed;
    if (b.old_layout != needed && !b.discard) b.src |= h.last_write | h.reads_since_write;
    h.layout = needed;
  }

  void derive_barriers() {
    std::vector<Hazard> slot_state(out_.slots.size());
    std::vector<uint32_t> slot_occupant(out_.slots.size(), kNoResource);
    std::vector<Hazard> imported_state(resources_.size());
    std::vector<bool> imported_used(resources_.size(), false);
    for (size_t r = 0; r < resources_.size(); ++r) {
      if (resources_[r].imported) imported_state[r] = imported_initial_state(resources_[r].import_access);
    }

    for (CompiledPass& cp : out_.order) {
      for (const auto& [r, access] : combined_[cp.pass]) {
        const ResourceInfo& info = resources_[r];
        const bool image = info.kind == ResourceKind::Image;
        Barrier b;
        b.kind = info.kind;
        b.resource = r;
        b.dst = access;
        if (info.imported) {
          Hazard& h = imported_state[r];
          const bool first_use = !imported_used[r];
          imported_used[r] = true;
          // An image nobody accessed before has nothing worth keeping; otherwise its contents
          // are the point of importing it.
          const bool discard = first_use && image && info.import_access == Access::None;
          b.src = needed_src(h, access);
          b.discard = discard;
          if (image) transition(h, access, b);
          b.memory = has_write(b.src);
          if (any(b.src) || discard || b.old_layout != b.new_layout) cp.barriers.push_back(b);
          apply(h, access);
          continue;
        }
        const int32_t slot = out_.slot_of[r];
        b.physical = slot;
        Hazard& h = slot_state[static_cast<size_t>(slot)];
        uint32_t& occupant = slot_occupant[static_cast<size_t>(slot)];
        if (occupant != r) {
          // A new occupant: wait for everything the previous one did to the memory; an image
          // starts from an undefined layout because the previous contents are not wanted.
          b.src = occupant == kNoResource ? Access::None : h.last_write | h.reads_since_write;
          b.memory = has_write(b.src);
          b.discard = image;
          if (image) transition(h, access, b);
          if (image || any(b.src)) cp.barriers.push_back(b);
          occupant = r;
          const ImageLayout layout = h.layout;
          h = Hazard{};
          h.layout = layout;
        } else {
          b.src = needed_src(h, access);
          if (image) transition(h, access, b);
          b.memory = has_write(b.src);
          if (any(b.src) || b.old_layout != b.new_layout) cp.barriers.push_back(b);
        }
        apply(h, access);
      }
    }

    for (uint32_t r = 0; r < resources_.size(); ++r) {
      const ResourceInfo& info = resources_[r];
      if (!info.exported) continue;
      const Hazard* h = nullptr;
      Barrier b;
      if (info.imported) {
        h = &imported_state[r];
      } else if (out_.slot_of[r] >= 0) {
        h = &slot_state[static_cast<size_t>(out_.slot_of[r])];
        b.physical = out_.slot_of[r];
      }
      if (!h) continue;
      b.kind = info.kind;
      b.resource = r;
      b.src = needed_src(*h, info.export_access);
      b.dst = info.export_access;
      if (info.kind == ResourceKind::Image) {
        Hazard copy = *h;
        transition(copy, info.export_access, b);
      }
      b.memory = has_write(b.src);
      if (any(b.src) || b.old_layout != b.new_layout) out_.final_barriers.push_back(b);
    }
  }

  const std::vector<PassInfo>& passes_;
  const std::vector<ResourceInfo>& resources_;
  std::vector<std::string>& problems_;

  std::vector<std::vector<std::vector<uint32_t>>> readers_;  // [resource][version] = passes
  std::vector<std::vector<ReadUse>> reads_of_pass_;           // [pass] = versions it reads
  std::vector<std::vector<ReadUse>> writes_of_pass_;          // [pass] = versions it writes over
  std::vector<std::vector<std::pair<uint32_t, Access>>> combined_;  // [pass] = (resource, union)
  std::vector<std::vector<Edge>> out_edges_;
  std::set<std::pair<uint32_t, uint32_t>> edge_set_;
  std::vector<bool> live_;
  std::vector<Access> usage_;  // [resource] = union of live accesses and the export access
  CompiledGraph out_;
};

std::string join_problems(const std::vector<std::string>& problems) {
  std::string out = "render graph: " + std::to_string(problems.size()) + " problem(s):";
  for (const std::string& p : problems) out += "\n" + p;
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
std::string to_string(Access a) {
  static constexpr std::pair<Access, const char*> kNames[] = {
      {Access::StorageRead, "storage-read"},   {Access::StorageWrite, "storage-write"},
      {Access::UniformRead, "uniform-read"},   {Access::SampledRead, "sampled-read"},
      {Access::TransferRead, "transfer-read"}, {Access::TransferWrite, "transfer-write"},
      {Access::HostRead, "host-read"},         {Access::HostWrite, "host-write"},
  };
  if (a == Access::None) return "none";
  std::string out;
  uint32_t rest = bits(a);
  for (const auto& [bit, name] : kNames) {
    if (!any(a & bit)) continue;
    if (!out.empty()) out += '|';
    out += name;
    rest &= ~bits(bit);
  }
  if (rest != 0) {
    std::ostringstream unknown;
    unknown << "unknown-0x" << std::hex << rest;
    if (!out.empty()) out += '|';
    out += unknown.str();
  }
  return out;
}

const char* to_string(ImageLayout layout) {
  switch (layout) {
    case ImageLayout::Undefined:
      return "undefined";
    case ImageLayout::General:
      return "general";
    case ImageLayout::TransferSrc:
      return "transfer-src";
    case ImageLayout::TransferDst:
      return "transfer-dst";
  }
  return "?";
}

ImageLayout layout_for(Access a) {
  if (a == Access::TransferRead) return ImageLayout::TransferSrc;
  if (a == Access::TransferWrite) return ImageLayout::TransferDst;
  return ImageLayout::General;
}

const char* to_string(ImageFormat f) {
  switch (f) {
    case ImageFormat::RGBA32F: return "rgba32f";
    case ImageFormat::RGBA16F: return "rgba16f";
    case ImageFormat::RG32F: return "rg32f";
    case ImageFormat::R32F: return "r32f";
    case ImageFormat::R32UI: return "r32ui";
    case ImageFormat::RGBA8: return "rgba8";
    case ImageFormat::RGBA32UI: return "rgba32ui";
  }
  return "unknown-format";
}

uint32_t bytes_per_texel(ImageFormat f) {
  switch (f) {
    case ImageFormat::RGBA32F: return 16;
    case ImageFormat::RGBA16F: return 8;
    case ImageFormat::RG32F: return 8;
    case ImageFormat::R32F: return 4;
    case ImageFormat::R32UI: return 4;
    case ImageFormat::RGBA8: return 4;
    case ImageFormat::RGBA32UI: return 16;
  }
  return 0;
}

GraphError::GraphError(std::vector<std::string> problems)
    : Error(join_problems(problems)), problems_(std::move(problems)) {}

// ---------------------------------------------------------------------------------------------
BufferHandle PassBuilder::create(std::string name, const BufferDesc& desc) {
  if (desc.size_bytes == 0) {
    graph_.problems_.push_back(pass_label(graph_.passes_, pass_) + " creates buffer \"" + name +
                               "\" with size_bytes = 0; give the buffer its size in bytes");
  }
  ResourceInfo info;
  info.name = std::move(name);
  info.kind = ResourceKind::Buffer;
  info.buffer = desc;
  return BufferHandle{graph_.id_, graph_.add_resource(std::move(info), pass_), 0};
}

ImageHandle PassBuilder::create(std::string name, const ImageDesc& desc) {
  if (desc.width == 0 || desc.height == 0) {
    graph_.problems_.push_back(pass_label(graph_.passes_, pass_) + " creates image \"" + name +
                               "\" of " + std::to_string(desc.width) + "x" +
                               std::to_string(desc.height) +
                               " texels; give the image a width and height of at least 1");
  }
  ResourceInfo info;
  info.name = std::move(name);
  info.kind = ResourceKind::Image;
  info.image = desc;
  return ImageHandle{graph_.id_, graph_.add_resource(std::move(info), pass_), 0};
}

BufferHandle PassBuilder::read(BufferHandle h, Access access) {
  h.version = graph_.declare(ResourceKind::Buffer, h.graph_id, h.index, h.version, pass_, access, false);
  return h;
}

ImageHandle PassBuilder::read(ImageHandle h, Access access) {
  h.version = graph_.declare(ResourceKind::Image, h.graph_id, h.index, h.version, pass_, access, false);
  return h;
}

BufferHandle PassBuilder::write(BufferHandle h, Access access) {
  h.version = graph_.declare(ResourceKind::Buffer, h.graph_id, h.index, h.version, pass_, access, true);
  return h;
}

ImageHandle PassBuilder::write(ImageHandle h, Access access) {
  h.version = graph_.declare(ResourceKind::Image, h.graph_id, h.index, h.version, pass_, access, true);
  return h;
}

// ---------------------------------------------------------------------------------------------
Graph::Graph() : id_(g_next_graph_id.fetch_add(1)) {}

void Graph::add_pass(std::string name, const std::function<ExecuteFn(PassBuilder&)>& setup) {
  const uint32_t pass = static_cast<uint32_t>(passes_.size());
  if (name.empty()) {
    problems_.push_back("pass #" + std::to_string(pass) +
                        " has an empty name; give every pass a unique kebab-case name "
                        "(\"sg-direct\")");
  } else if (const int32_t other = find_pass(name); other >= 0) {
    problems_.push_back("pass \"" + name + "\" (#" + std::to_string(pass) +
                        ") has the same name as pass #" + std::to_string(other) +
                        "; give every pass a unique name so that dumps, timings and errors "
                        "can tell them apart");
  }
  // The pass exists before its setup runs, so the builder can name it in problems.
  passes_.push_back(PassInfo{std::move(name), {}, {}});
  if (setup) {
    PassBuilder builder(*this, pass);
    ExecuteFn execute = setup(builder);
    passes_[pass].execute = std::move(execute);
  }
}

uint32_t Graph::add_resource(ResourceInfo info, uint32_t creator) {
  const std::string who = creator == kNoPass ? "import of " + resource_label(info)
                                             : pass_label(passes_, creator) + " creates " +
                                                   resource_label(info);
  if (info.name.empty()) {
    problems_.push_back(who + ": the " + kind_name(info.kind) +
                        " has an empty name; give every resource a unique kebab-case name "
                        "(\"sg-coefficients\")");
  } else {
    for (size_t i = 0; i < resources_.size(); ++i) {
      if (resources_[i].name != info.name) continue;
      const std::string origin = created_by_[i] == kNoPass
                                     ? std::string("imported")
                                     : "created by " + pass_label(passes_, created_by_[i]);
      problems_.push_back(who + ", but a resource with that name already exists (" + origin +
                          "); give each resource a unique name");
      break;
    }
  }
  info.latest_version = 0;
  info.writer_of_version.assign(1, kNoPass);  // version 0 has no writer
  resources_.push_back(std::move(info));
  created_by_.push_back(creator);
  return static_cast<uint32_t>(resources_.size() - 1);
}

BufferHandle Graph::import(std::string name, const BufferDesc& desc, ImportedPhysical* physical,
                           Access last_access) {
  ResourceInfo info;
  info.name = std::move(name);
  info.kind = ResourceKind::Buffer;
  info.buffer = desc;
  info.imported = true;
  info.import_access = last_access;
  info.physical = physical;
  return BufferHandle{id_, add_resource(std::move(info), kNoPass), 0};
}

ImageHandle Graph::import(std::string name, const ImageDesc& desc, ImportedPhysical* physical,
                          Access last_access) {
  ResourceInfo info;
  info.name = std::move(name);
  info.kind = ResourceKind::Image;
  info.image = desc;
  info.imported = true;
  info.import_access = last_access;
  info.physical = physical;
  return ImageHandle{id_, add_resource(std::move(info), kNoPass), 0};
}

void Graph::export_resource(BufferHandle h, Access then) {
  declare_export(ResourceKind::Buffer, h.graph_id, h.index, h.version, then);
}

void Graph::export_resource(ImageHandle h, Access then) {
  declare_export(ResourceKind::Image, h.graph_id, h.index, h.version, then);
}

void Graph::declare_export(ResourceKind kind, uint32_t graph_id, uint32_t index, uint32_t version,
                           Access then) {
  if (!check_handle(kind, graph_id, index, version, kNoPass, "export")) return;
  ResourceInfo& r = resources_[index];
  if (any(then & Access::HostWrite)) {
    problems_.push_back("export of " + version_label(r, version) + " as " + to_string(then) +
                        ": host-write is only an import access (the host wrote before the graph "
                        "ran); export with the access made after the graph, e.g. host-read or "
                        "storage-read");
    return;
  }
  if (r.exported) {
    if (r.export_version != version || r.export_access != then) {
      problems_.push_back(resource_label(r) + " is exported twice (@" +
                          std::to_string(r.export_version) + " as " + to_string(r.export_access) +
                          ", then @" + std::to_string(version) + " as " + to_string(then) +
                          "); export each resource once, at the version the outside world needs");
    }
    return;
  }
  r.exported = true;
  r.export_version = version;
  r.export_access = then;
}

bool Graph::check_handle(ResourceKind kind, uint32_t graph_id, uint32_t index, uint32_t version,
                         uint32_t pass, const char* what) {
  const std::string who = pass == kNoPass ? std::string("export_resource()") : pass_label(passes_, pass);
  const std::string handle = std::string(kind_name(kind)) + " handle #" + std::to_string(index) +
                             "@" + std::to_string(version);
  if (index == UINT32_MAX) {
    problems_.push_back(who + ": " + what + " of an invalid (default-constructed) " +
                        kind_name(kind) +
                        " handle; use a handle returned by create(), import() or write()");
    return false;
  }
  if (graph_id != id_) {
    problems_.push_back(who + ": " + what + " of a stale " + handle + " from graph " +
                        std::to_string(graph_id) + ", but this is graph " + std::to_string(id_) +
                        ": the handle comes from another Graph or from before reset(); use the "
                        "handles this graph returned since its last reset()");
    return false;
  }
  if (index >= resources_.size()) {
    problems_.push_back(who + ": " + what + " of " + handle + ", but this graph has only " +
                        std::to_string(resources_.size()) +
                        " resources; use a handle returned by this graph");
    return false;
  }
  const ResourceInfo& r = resources_[index];
  if (r.kind != kind) {
    problems_.push_back(who + ": " + what + " of " + handle + ", which names " +
                        resource_label(r) + "; use the handle returned for it");
    return false;
  }
  if (version > r.latest_version) {
    problems_.push_back(who + ": " + what + " of " + version_label(r, version) +
                        ", but its latest version is @" + std::to_string(r.latest_version) +
                        "; use the handle returned by the last write() of it");
    return false;
  }
  return true;
}

uint32_t Graph::declare(ResourceKind kind, uint32_t graph_id, uint32_t index, uint32_t version,
                        uint32_t pass, Access access, bool is_write) {
  const char* what = is_write ? "write" : "read";
  if (!check_handle(kind, graph_id, index, version, pass, what)) return version;
  ResourceInfo& r = resources_[index];
  const std::string who = pass_label(passes_, pass);
  bool access_ok = true;
  if (any(access & kHostAccesses)) {
    problems_.push_back(who + (is_write ? " writes " : " reads ") + version_label(r, version) +
                        " with " + to_string(access) +
                        ": host accesses happen outside the graph; use host-write only as an "
                        "import access and host-read only as an export access, and copy through "
                        "a host-visible buffer in a transfer pass");
    access_ok = false;
  } else if (!is_write && (!has_read(access) || has_write(access))) {
    problems_.push_back(who + " reads " + version_label(r, version) + " with " + to_string(access) +
                        ", which is not a read access; read with storage-read, uniform-read, "
                        "sampled-read or transfer-read, or use write() (storage-read|storage-write "
                        "for read-modify-write)");
    access_ok = false;
  } else if (is_write && !has_write(access)) {
    problems_.push_back(who + " writes " + version_label(r, version) + " with " + to_string(access) +
                        ", which has no write; write with storage-write, transfer-write or "
                        "storage-read|storage-write, or use read() if the pass only reads it");
    access_ok = false;
  }

  if (!is_write) {
    if (access_ok) passes_[pass].accesses.push_back(AccessDecl{kind, index, version, access});
    return version;
  }

  // Even a rejected write produces the next version, so later declarations stay consistent and
  // the problem list is not flooded with follow-on "version beyond latest" reports.
  const uint32_t next = version + 1;
  if (next <= r.latest_version) {
    const uint32_t other = r.writer_of_version[next];
    if (other != pass) {
      problems_.push_back("write-write conflict on " + resource_label(r) + ": " +
                          pass_label(passes_, other) + " and " + who + " both write over @" +
                          std::to_string(version) + " (each would produce @" +
                          std::to_string(next) + "); let " + who +
                          " write the handle the first writer returned (@" +
                          std::to_string(next) + "), or write a resource of its own");
      return next;
    }
    // The same pass writing the same version twice (say, two dispatches): one write.
  } else {
    r.latest_version = next;
    r.writer_of_version.resize(next + 1, kNoPass);
    r.writer_of_version[next] = pass;
  }
  if (access_ok) passes_[pass].accesses.push_back(AccessDecl{kind, index, version, access});
  return next;
}

// ---------------------------------------------------------------------------------------------
const CompiledGraph& Graph::compile() {
  // A failed compile must not leave an older result around for the executor to run.
  compiled_.reset();
  std::vector<std::string> problems = problems_;
  CompiledGraph result = Compiler(passes_, resources_, problems).run();
  if (!problems.empty()) throw GraphError(std::move(problems));
  compiled_ = std::make_unique<CompiledGraph>(std::move(result));
  return *compiled_;
}

const CompiledGraph& Graph::compiled() const {
  if (!compiled_) {
    throw Error("render graph " + std::to_string(id_) +
                ": there is no compiled graph; call compile() and fix the problems it reports "
                "before executing, dumping or querying culling");
  }
  return *compiled_;
}

void Graph::reset() {
  id_ = g_next_graph_id.fetch_add(1);
  passes_.clear();
  resources_.clear();
  problems_.clear();
  created_by_.clear();
  compiled_.reset();
}

int32_t Graph::find_pass(const std::string& name) const {
  for (size_t i = 0; i < passes_.size(); ++i) {
    if (passes_[i].name == name) return static_cast<int32_t>(i);
  }
  return -1;
}

bool Graph::is_culled(const std::string& pass_name) const {
  const CompiledGraph& c = compiled();
  const int32_t pass = find_pass(pass_name);
  if (pass < 0) {
    throw Error("is_culled(\"" + pass_name + "\"): graph " + std::to_string(id_) +
                " has no pass of that name; check it against the names given to add_pass()");
  }
  return std::binary_search(c.culled.begin(), c.culled.end(), static_cast<uint32_t>(pass));
}

}  // namespace sgb::graph
