// Human-readable views of a compiled graph: a text listing for logs and test failures, and a
// Graphviz digraph (dot -Tsvg) to see the shape of a frame at a glance.
#include <sstream>

#include "graph/render_graph.h"

namespace sgb::graph {
namespace {

const char* kind_name(ResourceKind kind) {
  return kind == ResourceKind::Buffer ? "buffer" : "image";
}

std::string desc_text(ResourceKind kind, const BufferDesc& buffer, const ImageDesc& image) {
  std::ostringstream out;
  if (kind == ResourceKind::Buffer) {
    out << buffer.size_bytes << " bytes" << (buffer.host_visible ? " host-visible" : "");
  } else {
    out << image.width << "x" << image.height << " " << to_string(image.format);
  }
  return out.str();
}

std::string resource_text(const ResourceInfo& r) {
  return std::string(kind_name(r.kind)) + " \"" + r.name + "\"";
}

std::string barrier_text(const Graph& graph, const Barrier& b) {
  std::ostringstream out;
  out << "barrier " << resource_text(graph.resources()[b.resource]) << " ";
  if (b.physical < 0) {
    out << "(imported)";
  } else {
    out << "(slot " << b.physical << ")";
  }
  out << ": " << to_string(b.src) << " -> " << to_string(b.dst) << ", "
      << (b.memory ? "memory" : "execution only");
  if (b.discard) out << ", discard";
  if (b.kind == ResourceKind::Image && b.old_layout != b.new_layout)
    out << ", layout " << to_string(b.old_layout) << " -> " << to_string(b.new_layout);
  return out.str();
}

std::string pass_text(const Graph& graph, uint32_t pass) {
  const std::string& name = graph.passes()[pass].name;
  return (name.empty() ? std::string("(unnamed)") : name) + " (pass #" + std::to_string(pass) + ")";
}

// Graphviz double-quoted strings: quotes and backslashes must be escaped.
std::string dot_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out;
}

std::string version_node(uint32_t resource, uint32_t version) {
  // Appended piecewise: `"r" + std::to_string(...)` trips GCC 12's false -Wrestrict at -O3.
  std::string node = "r";
  node += std::to_string(resource);
  node += 'v';
  node += std::to_string(version);
  return node;
}

}  // namespace

std::string Graph::dump_text() const {
  const CompiledGraph& c = compiled();
  std::ostringstream out;
  out << "render graph " << id() << ": " << passes().size() << " passes (" << c.order.size()
      << " live, " << c.culled.size() << " culled), " << resources().size() << " resources, "
      << c.slots.size() << " physical slots\n";

  out << "passes in execution order:\n";
  for (size_t i = 0; i < c.order.size(); ++i) {
    const CompiledPass& cp = c.order[i];
    out << "  " << i << ". " << pass_text(*this, cp.pass) << "\n";
    for (const Barrier& b : cp.barriers) out << "       " << barrier_text(*this, b) << "\n";
    for (const AccessDecl& a : passes()[cp.pass].accesses) {
      const ResourceInfo& r = resources()[a.resource];
      if (has_write(a.access)) {
        out << "       write " << resource_text(r) << "@" << a.version << " -> @" << a.version + 1;
      } else {
        out << "       read  " << resource_text(r) << "@" << a.version;
      }
      out << " " << to_string(a.access) << "\n";
    }
  }
  if (c.order.empty()) out << "  none (nothing is exported)\n";

  out << "final barriers (after the last pass, to each export's access):\n";
  for (const Barrier& b : c.final_barriers) out << "  " << barrier_text(*this, b) << "\n";
  if (c.final_barriers.empty()) out << "  none\n";

  out << "culled passes:\n";
  for (uint32_t p : c.culled) out << "  culled: " << pass_text(*this, p) << "\n";
  if (c.culled.empty()) out << "  none\n";

  out << "resources:\n";
  for (size_t i = 0; i < resources().size(); ++i) {
    const ResourceInfo& r = resources()[i];
    out << "  " << resource_text(r) << " " << desc_text(r.kind, r.buffer, r.image) << ": ";
    if (r.imported) {
      out << "imported (last access " << to_string(r.import_access) << ")";
    } else {
      out << "transient";
    }
    if (r.exported) out << ", exported @" << r.export_version << " as " << to_string(r.export_access);
    out << ", latest @" << r.latest_version;
    const Lifetime& l = i < c.lifetimes.size() ? c.lifetimes[i] : Lifetime{};
    if (l.first < 0) {
      out << ", unused by live passes";
    } else {
      out << ", lifetime [" << l.first << ", " << l.last << "]";
    }
    const int32_t slot = i < c.slot_of.size() ? c.slot_of[i] : -1;
    if (slot >= 0) {
      out << ", slot " << slot;
    } else {
      out << ", no slot";
    }
    out << "\n";
  }

  out << "physical slots:\n";
  for (size_t s = 0; s < c.slots.size(); ++s) {
    const PhysicalSlot& slot = c.slots[s];
    out << "  slot " << s << ": " << kind_name(slot.kind) << " "
        << desc_text(slot.kind, slot.buffer, slot.image) << ", usage " << to_string(slot.usage)
        << ", occupants:";
    for (uint32_t r : slot.occupants) out << " \"" << resources()[r].name << "\"";
    out << "\n";
  }
  if (c.slots.empty()) out << "  none\n";
  return out.str();
}

std::string Graph::dump_graphviz() const {
  const CompiledGraph& c = compiled();
  std::vector<bool> culled(passes().size(), false);
  for (uint32_t p : c.culled) culled[p] = true;

  std::ostringstream out;
  out << "digraph \"render-graph-" << id() << "\" {\n";
  out << "  rankdir=LR;\n";
  for (size_t p = 0; p < passes().size(); ++p) {
    out << "  p" << p << " [shape=box, label=\"" << dot_escape(passes()[p].name);
    if (culled[p]) {
      out << "\\n(culled)\", style=dashed, color=grey, fontcolor=grey];\n";
    } else {
      out << "\"];\n";
    }
  }

  // One ellipse per version that something touches: declared accesses, imports, exports.
  std::vector<std::vector<bool>> shown(resources().size());
  for (size_t r = 0; r < resources().size(); ++r) {
    shown[r].assign(resources()[r].latest_version + 1, false);
    if (resources()[r].imported) shown[r][0] = true;
    if (resources()[r].exported) shown[r][resources()[r].export_version] = true;
  }
  for (const PassInfo& pass : passes()) {
    for (const AccessDecl& a : pass.accesses) {
      if (!has_write(a.access)) {
        shown[a.resource][a.version] = true;
        continue;
      }
      shown[a.resource][a.version + 1] = true;
      // A transient's version 0 is empty: a write from it has no edge to show.
      if (a.version > 0) shown[a.resource][a.version] = true;
    }
  }
  for (size_t r = 0; r < resources().size(); ++r) {
    const ResourceInfo& info = resources()[r];
    for (uint32_t v = 0; v < shown[r].size(); ++v) {
      if (!shown[r][v]) continue;
      out << "  " << version_node(static_cast<uint32_t>(r), v) << " [shape=ellipse, label=\""
          << dot_escape(info.name) << "@" << v;
      if (v == 0 && info.imported) out << "\\n(imported)";
      const bool exported = info.exported && info.export_version == v;
      if (exported) out << "\\n(exported as " << to_string(info.export_access) << ")";
      out << "\"" << (exported ? ", peripheries=2" : "") << "];\n";
    }
  }

  for (size_t p = 0; p < passes().size(); ++p) {
    for (const AccessDecl& a : passes()[p].accesses) {
      const std::string label = to_string(a.access);
      if (has_write(a.access)) {
        out << "  p" << p << " -> " << version_node(a.resource, a.version + 1) << " [label=\"write "
            << label << "\"];\n";
        // Writes keep what they do not overwrite: the earlier version flows into the writer.
        if (a.version > 0 || resources()[a.resource].imported) {
          out << "  " << version_node(a.resource, a.version) << " -> p" << p
              << " [style=dotted, label=\"keeps\"];\n";
        }
      } else {
        out << "  " << version_node(a.resource, a.version) << " -> p" << p << " [label=\"read "
            << label << "\"];\n";
      }
    }
  }
  out << "}\n";
  return out.str();
}

}  // namespace sgb::graph
