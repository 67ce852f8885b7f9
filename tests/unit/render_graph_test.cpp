// Unit tests of the render graph's setup and compile phases: ordering, culling, validation,
// lifetimes, aliasing and barrier placement. No Vulkan device is involved.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "graph/render_graph.h"

namespace sgb::graph {
namespace {

ExecuteFn noop() {
  return [](PassContext&) {};
}

constexpr BufferDesc kBuffer{256, false};
constexpr BufferDesc kHostBuffer{4096, true};
constexpr ImageDesc kImage{64, 32, ImageFormat::RGBA16F};
constexpr ImageDesc kOtherImage{64, 32, ImageFormat::RGBA32F};

std::vector<std::string> order_names(const Graph& g, const CompiledGraph& c) {
  std::vector<std::string> names;
  for (const CompiledPass& cp : c.order) names.push_back(g.passes()[cp.pass].name);
  return names;
}

std::vector<std::string> culled_names(const Graph& g, const CompiledGraph& c) {
  std::vector<std::string> names;
  for (uint32_t p : c.culled) names.push_back(g.passes()[p].name);
  return names;
}

const CompiledPass& compiled_pass(const Graph& g, const CompiledGraph& c, const std::string& name) {
  for (const CompiledPass& cp : c.order) {
    if (g.passes()[cp.pass].name == name) return cp;
  }
  ADD_FAILURE() << "pass \"" << name << "\" is not in the compiled order";
  static const CompiledPass kNone;
  return kNone;
}

int32_t position(const Graph& g, const CompiledGraph& c, const std::string& name) {
  for (size_t i = 0; i < c.order.size(); ++i) {
    if (g.passes()[c.order[i].pass].name == name) return static_cast<int32_t>(i);
  }
  return -1;
}

const Barrier* barrier_on(const CompiledPass& cp, uint32_t resource) {
  for (const Barrier& b : cp.barriers) {
    if (b.resource == resource) return &b;
  }
  return nullptr;
}

const Barrier* final_barrier_on(const CompiledGraph& c, uint32_t resource) {
  for (const Barrier& b : c.final_barriers) {
    if (b.resource == resource) return &b;
  }
  return nullptr;
}

// Compiles a graph that must fail and returns its problems.
std::vector<std::string> compile_problems(Graph& g) {
  try {
    g.compile();
  } catch (const GraphError& e) {
    return e.problems();
  }
  ADD_FAILURE() << "compile() succeeded but problems were expected";
  return {};
}

bool contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

// The problem that mentions every one of `needles`, or "" (and a failure) if none does.
std::string problem_with(const std::vector<std::string>& problems,
                         const std::vector<std::string>& needles) {
  for (const std::string& p : problems) {
    if (std::all_of(needles.begin(), needles.end(), [&](const std::string& n) { return contains(p, n); })) {
      return p;
    }
  }
  std::string all;
  for (const std::string& p : problems) all += "\n  " + p;
  ADD_FAILURE() << "no problem mentions all of the expected words; problems:" << all;
  return {};
}

// Invariants that every successful compile must satisfy, whatever the graph.
void expect_consistent(const Graph& g, const CompiledGraph& c) {
  std::vector<int32_t> pos(g.passes().size(), -1);
  for (size_t i = 0; i < c.order.size(); ++i) pos[c.order[i].pass] = static_cast<int32_t>(i);
  EXPECT_EQ(c.order.size() + c.culled.size(), g.passes().size());
  for (const CompiledPass& cp : c.order) {
    // Readers run after the writer of the version they read, writers after the previous one.
    for (const AccessDecl& a : g.passes()[cp.pass].accesses) {
      const ResourceInfo& r = g.resources()[a.resource];
      if (a.version > 0) {
        const uint32_t writer = r.writer_of_version[a.version];
        if (writer != cp.pass) {
          EXPECT_LT(pos[writer], pos[cp.pass]) << g.passes()[cp.pass].name << " runs before the writer of "
                                               << r.name << "@" << a.version;
        }
      }
    }
    // At most one barrier per resource per pass.
    for (size_t i = 0; i < cp.barriers.size(); ++i) {
      for (size_t j = i + 1; j < cp.barriers.size(); ++j) {
        EXPECT_NE(cp.barriers[i].resource, cp.barriers[j].resource)
            << "two barriers on one resource before " << g.passes()[cp.pass].name;
      }
    }
  }
  // Occupants of a slot have its description and lifetimes that do not overlap.
  ASSERT_EQ(c.slot_of.size(), g.resources().size());
  for (size_t s = 0; s < c.slots.size(); ++s) {
    const PhysicalSlot& slot = c.slots[s];
    for (size_t i = 0; i < slot.occupants.size(); ++i) {
      const ResourceInfo& r = g.resources()[slot.occupants[i]];
      EXPECT_FALSE(r.imported);
      EXPECT_EQ(r.kind, slot.kind);
      if (r.kind == ResourceKind::Image) {
        EXPECT_EQ(r.image, slot.image);
      } else {
        EXPECT_EQ(r.buffer, slot.buffer);
      }
      EXPECT_EQ(c.slot_of[slot.occupants[i]], static_cast<int32_t>(s));
      if (i > 0) {
        EXPECT_LT(c.lifetimes[slot.occupants[i - 1]].last, c.lifetimes[slot.occupants[i]].first)
            << "slot " << s << " holds two live resources at once";
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Strings and small helpers

TEST(RenderGraphStrings, AccessToStringJoinsBitNamesAndSaysNoneForNone) {
  EXPECT_EQ(to_string(Access::None), "none");
  EXPECT_EQ(to_string(Access::StorageRead), "storage-read");
  EXPECT_EQ(to_string(Access::StorageRead | Access::TransferWrite), "storage-read|transfer-write");
  EXPECT_EQ(to_string(Access::StorageReadWrite), "storage-read|storage-write");
  EXPECT_EQ(to_string(Access::HostRead | Access::HostWrite | Access::UniformRead | Access::SampledRead |
                      Access::TransferRead),
            "uniform-read|sampled-read|transfer-read|host-read|host-write");
}

TEST(RenderGraphStrings, ImageFormatsHaveNamesAndTexelSizes) {
  EXPECT_STREQ(to_string(ImageFormat::RGBA32F), "rgba32f");
  EXPECT_STREQ(to_string(ImageFormat::RGBA16F), "rgba16f");
  EXPECT_STREQ(to_string(ImageFormat::RG32F), "rg32f");
  EXPECT_STREQ(to_string(ImageFormat::R32F), "r32f");
  EXPECT_STREQ(to_string(ImageFormat::R32UI), "r32ui");
  EXPECT_STREQ(to_string(ImageFormat::RGBA8), "rgba8");
  EXPECT_STREQ(to_string(ImageFormat::RGBA32UI), "rgba32ui");
  EXPECT_EQ(bytes_per_texel(ImageFormat::RGBA32F), 16u);
  EXPECT_EQ(bytes_per_texel(ImageFormat::RGBA16F), 8u);
  EXPECT_EQ(bytes_per_texel(ImageFormat::RG32F), 8u);
  EXPECT_EQ(bytes_per_texel(ImageFormat::R32F), 4u);
  EXPECT_EQ(bytes_per_texel(ImageFormat::R32UI), 4u);
  EXPECT_EQ(bytes_per_texel(ImageFormat::RGBA8), 4u);
  EXPECT_EQ(bytes_per_texel(ImageFormat::RGBA32UI), 16u);
}

TEST(RenderGraphStrings, GraphErrorCountsProblemsAndListsOnePerLine) {
  const GraphError e({"first problem", "second problem"});
  EXPECT_STREQ(e.what(), "render graph: 2 problem(s):\nfirst problem\nsecond problem");
  ASSERT_EQ(e.problems().size(), 2u);
  const Error& base = e;  // callers catch sgb::Error
  EXPECT_TRUE(contains(base.what(), "second problem"));
}

// ---------------------------------------------------------------------------------------------
// Ordering

TEST(RenderGraphOrder, LinearChainRunsInDependencyOrder) {
  Graph g;
  BufferHandle x, y, z;
  g.add_pass("make-x", [&](PassBuilder& b) {
    x = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("x-to-y", [&](PassBuilder& b) {
    b.read(x);
    y = b.write(b.create("y", kBuffer));
    return noop();
  });
  g.add_pass("y-to-z", [&](PassBuilder& b) {
    b.read(y);
    z = b.write(b.create("z", kBuffer));
    return noop();
  });
  g.export_resource(z, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"make-x", "x-to-y", "y-to-z"}));
  EXPECT_TRUE(c.culled.empty());
  EXPECT_EQ(x.version, 1u);
  EXPECT_EQ(g.resources()[x.index].writer_of_version[1], 0u);
  expect_consistent(g, c);
}

TEST(RenderGraphOrder, IndependentPassesKeepDeclarationOrder) {
  Graph g;
  std::vector<std::string> names{"delta", "alpha", "charlie", "bravo"};
  for (const std::string& name : names) {
    g.add_pass(name, [&](PassBuilder& b) {
      g.export_resource(b.write(b.create(name + "-out", kBuffer)), Access::StorageRead);
      return noop();
    });
  }
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), names);
}

TEST(RenderGraphOrder, ReadyPassWithLowestDeclarationIndexRunsFirst) {
  // "late" depends on "first"; "independent" is declared between them and is ready at once,
  // but "late" becomes ready only after "first": the stable order is first, independent, late.
  Graph g;
  BufferHandle a;
  g.add_pass("first", [&](PassBuilder& b) {
    a = b.write(b.create("a", kBuffer));
    return noop();
  });
  g.add_pass("independent", [&](PassBuilder& b) {
    g.export_resource(b.write(b.create("b", kBuffer)), Access::StorageRead);
    return noop();
  });
  g.add_pass("late", [&](PassBuilder& b) {
    b.read(a);
    g.export_resource(b.write(b.create("c", kBuffer)), Access::StorageRead);
    return noop();
  });
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"first", "independent", "late"}));
}

TEST(RenderGraphOrder, ReaderOfOldVersionRunsBeforeTheWriterOfTheNext) {
  // Versions share storage: "late-reader" reads x@1 but is declared after "overwrite" made
  // x@2, so it must be moved in front of "overwrite" (write-after-read).
  Graph g;
  BufferHandle x1, x2;
  g.add_pass("fill", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("overwrite", [&](PassBuilder& b) {
    x2 = b.write(x1);
    return noop();
  });
  g.add_pass("late-reader", [&](PassBuilder& b) {
    b.read(x1);
    g.export_resource(b.write(b.create("y", kBuffer)), Access::StorageRead);
    return noop();
  });
  g.export_resource(x2, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"fill", "late-reader", "overwrite"}));
  // The overwrite waits for the read to finish; no memory dependency is needed for that.
  const Barrier* war = barrier_on(compiled_pass(g, c, "overwrite"), x1.index);
  ASSERT_NE(war, nullptr);
  EXPECT_EQ(war->src, Access::StorageRead);
  EXPECT_EQ(war->dst, Access::StorageWrite);
  EXPECT_FALSE(war->memory);
  expect_consistent(g, c);
}

TEST(RenderGraphOrder, PassMayReadAndWriteTheSameResource) {
  Graph g;
  BufferHandle x1, x2;
  g.add_pass("fill", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("accumulate", [&](PassBuilder& b) {
    b.read(x1);
    x2 = b.write(x1);
    return noop();
  });
  g.export_resource(x2, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"fill", "accumulate"}));
  const CompiledPass& acc = compiled_pass(g, c, "accumulate");
  ASSERT_EQ(acc.barriers.size(), 1u);  // read and write combine into one barrier
  EXPECT_EQ(acc.barriers[0].src, Access::StorageWrite);
  EXPECT_EQ(acc.barriers[0].dst, Access::StorageReadWrite);
  EXPECT_TRUE(acc.barriers[0].memory);
}

// ---------------------------------------------------------------------------------------------
// Culling

TEST(RenderGraphCulling, PassWhoseOutputIsNotExportedIsCulledAndTheDumpSaysSo) {
  Graph g;
  ImageHandle hdr;
  g.add_pass("shade", [&](PassBuilder& b) {
    hdr = b.write(b.create("hdr", kOtherImage));
    return noop();
  });
  g.add_pass("tonemap-preview", [&](PassBuilder& b) {
    b.read(hdr);
    b.write(b.create("preview", ImageDesc{64, 32, ImageFormat::RGBA8}));
    return noop();
  });
  g.export_resource(hdr);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"shade"}));
  EXPECT_EQ(culled_names(g, c), (std::vector<std::string>{"tonemap-preview"}));
  EXPECT_TRUE(g.is_culled("tonemap-preview"));
  EXPECT_FALSE(g.is_culled("shade"));
  const std::string dump = g.dump_text();
  EXPECT_TRUE(contains(dump, "culled: tonemap-preview")) << dump;
  // The preview image is used by no live pass: no lifetime, no slot.
  const uint32_t preview = 1;
  ASSERT_EQ(g.resources()[preview].name, "preview");
  EXPECT_EQ(c.slot_of[preview], -1);
  EXPECT_EQ(c.lifetimes[preview].first, -1);
  EXPECT_EQ(c.lifetimes[preview].last, -1);
}

TEST(RenderGraphCulling, PassOnlyFeedingACulledPassIsCulledToo) {
  Graph g;
  BufferHandle t, kept;
  g.add_pass("make-temp", [&](PassBuilder& b) {
    t = b.write(b.create("temp", kBuffer));
    return noop();
  });
  g.add_pass("use-temp", [&](PassBuilder& b) {
    b.read(t);
    b.write(b.create("unexported", kBuffer));
    return noop();
  });
  g.add_pass("real-work", [&](PassBuilder& b) {
    kept = b.write(b.create("kept", kBuffer));
    return noop();
  });
  g.export_resource(kept, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"real-work"}));
  EXPECT_EQ(culled_names(g, c), (std::vector<std::string>{"make-temp", "use-temp"}));
}

TEST(RenderGraphCulling, ExportKeepsItsWholeChainIncludingEarlierWriters) {
  // "refine" writes on top of what "base" wrote, so "base" stays live although nothing reads
  // x@1 directly; "inputs" feeds "base" through a read.
  Graph g;
  BufferHandle in, x1, x2;
  g.add_pass("inputs", [&](PassBuilder& b) {
    in = b.write(b.create("in", kBuffer), Access::TransferWrite);
    return noop();
  });
  g.add_pass("base", [&](PassBuilder& b) {
    b.read(in);
    x1 = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("refine", [&](PassBuilder& b) {
    x2 = b.write(x1);
    return noop();
  });
  g.export_resource(x2, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"inputs", "base", "refine"}));
  EXPECT_TRUE(c.culled.empty());
  // WAW: the second write waits for the first with a memory dependency.
  const Barrier* waw = barrier_on(compiled_pass(g, c, "refine"), x1.index);
  ASSERT_NE(waw, nullptr);
  EXPECT_EQ(waw->src, Access::StorageWrite);
  EXPECT_TRUE(waw->memory);
  // Exporting x@1 instead would not need "refine": it is culled, and "base" is the last writer.
  Graph g2;
  BufferHandle y1;
  g2.add_pass("base", [&](PassBuilder& b) {
    y1 = b.write(b.create("y", kBuffer));
    return noop();
  });
  g2.add_pass("refine", [&](PassBuilder& b) {
    b.write(y1);
    return noop();
  });
  g2.export_resource(y1, Access::StorageRead);
  const CompiledGraph& c2 = g2.compile();
  EXPECT_EQ(order_names(g2, c2), (std::vector<std::string>{"base"}));
  EXPECT_TRUE(g2.is_culled("refine"));
}

TEST(RenderGraphCulling, GraphWithoutExportsCullsEverything) {
  Graph g;
  g.add_pass("orphan", [&](PassBuilder& b) {
    b.write(b.create("nobody-wants-this", kBuffer));
    return noop();
  });
  const CompiledGraph& c = g.compile();
  EXPECT_TRUE(c.order.empty());
  EXPECT_EQ(culled_names(g, c), (std::vector<std::string>{"orphan"}));
  EXPECT_TRUE(c.slots.empty());
  EXPECT_TRUE(c.final_barriers.empty());
}

TEST(RenderGraphCulling, ImportedVersionZeroNeedsNoWriter) {
  Graph g;
  const BufferHandle env = g.import("env-sg", kBuffer, nullptr, Access::StorageRead);
  BufferHandle out;
  g.add_pass("use-env", [&](PassBuilder& b) {
    b.read(env);
    out = b.write(b.create("out", kBuffer));
    return noop();
  });
  g.export_resource(out, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"use-env"}));
  EXPECT_EQ(c.slot_of[env.index], -1);  // imported: the executor owns it
  EXPECT_EQ(c.lifetimes[env.index].first, 0);
  EXPECT_EQ(c.lifetimes[env.index].last, 0);
  // Imported with a read-only last access and read again: no barrier at all.
  EXPECT_EQ(barrier_on(c.order[0], env.index), nullptr);
}

// ---------------------------------------------------------------------------------------------
// Validation: every problem names the pass and the resource and is reported at once.

TEST(RenderGraphValidation, CycleIsReportedWithThePassNamesAlongIt) {
  // "scatter" writes r@0 -> r@1 and s@0 -> s@1; "gather" reads r@0 (so it must run before
  // scatter overwrites it) and s@1 (so it must run after scatter): no order works.
  Graph g;
  const BufferHandle r0 = g.import("r", kBuffer, nullptr, Access::StorageWrite);
  BufferHandle r1, s1;
  g.add_pass("scatter", [&](PassBuilder& b) {
    r1 = b.write(r0);
    s1 = b.write(b.create("s", kBuffer));
    return noop();
  });
  g.add_pass("gather", [&](PassBuilder& b) {
    b.read(r0);
    b.read(s1);
    g.export_resource(b.write(b.create("out", kBuffer)), Access::StorageRead);
    return noop();
  });
  g.export_resource(r1, Access::StorageRead);
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_TRUE(contains(problems[0], "cycle: scatter -> gather -> scatter")) << problems[0];
  EXPECT_TRUE(contains(problems[0], "\"r\"")) << problems[0];
  EXPECT_TRUE(contains(problems[0], "\"s\"")) << problems[0];
  EXPECT_THROW(g.compiled(), Error);
}

TEST(RenderGraphValidation, CycleAmongCulledPassesIsStillReported) {
  Graph g;
  const BufferHandle r0 = g.import("r", kBuffer, nullptr);
  BufferHandle s1;
  g.add_pass("scatter", [&](PassBuilder& b) {
    b.write(r0);
    s1 = b.write(b.create("s", kBuffer));
    return noop();
  });
  g.add_pass("gather", [&](PassBuilder& b) {
    b.read(r0);
    b.read(s1);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  problem_with(problems, {"cycle:", "scatter", "gather"});
}

TEST(RenderGraphValidation, ReadOfUnwrittenTransientIsAProblem) {
  Graph g;
  g.add_pass("eager-reader", [&](PassBuilder& b) {
    const BufferHandle fresh = b.create("fresh", kBuffer);
    b.read(fresh);
    g.export_resource(b.write(b.create("out", kBuffer)), Access::StorageRead);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);
  const std::string& p = problems[0];
  EXPECT_TRUE(contains(p, "eager-reader")) << p;
  EXPECT_TRUE(contains(p, "\"fresh\"@0")) << p;
  EXPECT_TRUE(contains(p, "no pass writes")) << p;
}

TEST(RenderGraphValidation, HandleFromAnotherGraphIsStale) {
  Graph other;
  const BufferHandle foreign = other.import("foreign", kBuffer, nullptr);
  Graph g;
  EXPECT_NE(g.id(), other.id());
  g.import("local", kBuffer, nullptr);  // index 0 exists here too: only the graph id tells
  g.add_pass("borrower", [&](PassBuilder& b) {
    b.read(foreign);
    g.export_resource(b.write(b.create("out", kBuffer)), Access::StorageRead);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_TRUE(contains(problems[0], "borrower")) << problems[0];
  EXPECT_TRUE(contains(problems[0], "stale")) << problems[0];
  EXPECT_TRUE(contains(problems[0], "reset()")) << problems[0];
}

TEST(RenderGraphValidation, HandleFromBeforeResetIsStale) {
  Graph g;
  const BufferHandle old = g.import("persistent", kBuffer, nullptr);
  const uint32_t old_id = g.id();
  g.reset();
  EXPECT_NE(g.id(), old_id);
  EXPECT_TRUE(g.passes().empty());
  EXPECT_TRUE(g.resources().empty());
  g.import("persistent", kBuffer, nullptr);  // same name and index as before: not a duplicate
  g.add_pass("after-reset", [&](PassBuilder& b) {
    b.read(old);
    return noop();
  });
  g.export_resource(old);
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 2u);
  problem_with(problems, {"after-reset", "stale"});
  problem_with(problems, {"export", "stale"});
}

TEST(RenderGraphValidation, DefaultConstructedHandleIsAProblem) {
  Graph g;
  g.add_pass("uses-nothing", [&](PassBuilder& b) {
    b.read(ImageHandle{});
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);
  problem_with(problems, {"uses-nothing", "invalid", "image"});
}

TEST(RenderGraphValidation, VersionBeyondTheLatestIsAProblem) {
  Graph g;
  const BufferHandle x = g.import("x", kBuffer, nullptr);
  g.add_pass("time-traveller", [&](PassBuilder& b) {
    BufferHandle future = x;
    future.version = 3;
    b.read(future);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);
  problem_with(problems, {"time-traveller", "\"x\"@3", "latest version is @0"});
}

TEST(RenderGraphValidation, HandleOfTheWrongKindIsAProblem) {
  Graph g;
  const BufferHandle buffer = g.import("a-buffer", kBuffer, nullptr);
  g.add_pass("confused", [&](PassBuilder& b) {
    b.read(ImageHandle{buffer.graph_id, buffer.index, buffer.version});
    return noop();
  });
  problem_with(compile_problems(g), {"confused", "image handle", "buffer \"a-buffer\""});
}

TEST(RenderGraphValidation, WriteWriteConflictNamesBothPasses) {
  Graph g;
  BufferHandle x1;
  g.add_pass("fill", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("first-writer", [&](PassBuilder& b) {
    g.export_resource(b.write(x1), Access::StorageRead);
    return noop();
  });
  g.add_pass("second-writer", [&](PassBuilder& b) {
    b.write(x1);  // should have written the handle first-writer returned
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);
  problem_with(problems, {"write-write conflict", "\"x\"", "first-writer",
                                                "second-writer", "@1"});
  EXPECT_EQ(g.resources()[x1.index].writer_of_version[2], 1u);  // the first writer keeps it
}

TEST(RenderGraphValidation, SamePassWritingTheSameVersionTwiceIsNoConflict) {
  Graph g;
  g.add_pass("two-dispatches", [&](PassBuilder& b) {
    const BufferHandle x = b.create("x", kBuffer);
    const BufferHandle a = b.write(x);
    const BufferHandle c = b.write(x, Access::TransferWrite);
    EXPECT_EQ(a.version, c.version);
    g.export_resource(c, Access::StorageRead);
    return noop();
  });
  const CompiledGraph& c = g.compile();
  ASSERT_EQ(c.order.size(), 1u);
  ASSERT_EQ(c.slots.size(), 1u);
  EXPECT_EQ(c.slots[0].usage, Access::StorageWrite | Access::TransferWrite | Access::StorageRead);
}

TEST(RenderGraphValidation, DuplicateAndEmptyNamesAreProblems) {
  Graph g;
  g.import("shared-name", kBuffer, nullptr);
  g.add_pass("twin", [&](PassBuilder& b) {
    b.create("shared-name", kBuffer);
    return noop();
  });
  g.add_pass("twin", [&](PassBuilder&) { return noop(); });
  g.add_pass("", [&](PassBuilder& b) {
    b.create("", kImage);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 4u);
  problem_with(problems, {"pass \"twin\"", "\"shared-name\"", "already exists", "imported"});
  problem_with(problems, {"\"twin\"", "same name", "#1"});
  problem_with(problems, {"pass #2", "empty name"});
  problem_with(problems, {"pass #2", "image", "empty name"});
}

TEST(RenderGraphValidation, ReadWithAWriteAccessAndWriteWithoutOneAreProblems) {
  Graph g;
  const BufferHandle x = g.import("x", kBuffer, nullptr);
  const BufferHandle y = g.import("y", kBuffer, nullptr);
  g.add_pass("wrong-read", [&](PassBuilder& b) {
    b.read(x, Access::StorageWrite);
    return noop();
  });
  g.add_pass("wrong-write", [&](PassBuilder& b) {
    const BufferHandle y1 = b.write(y, Access::StorageRead);
    EXPECT_EQ(y1.version, 1u);  // versioning goes on so later declarations are not flooded
    return noop();
  });
  g.add_pass("no-access", [&](PassBuilder& b) {
    b.read(x, Access::None);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 3u);
  problem_with(problems, {"wrong-read", "\"x\"@0", "storage-write", "not a read"});
  problem_with(problems, {"wrong-write", "\"y\"@0", "storage-read", "no write"});
  problem_with(problems, {"no-access", "\"x\"@0", "none", "not a read"});
}

TEST(RenderGraphValidation, HostAccessInsideAPassIsAProblem) {
  Graph g;
  const BufferHandle x = g.import("staging", kHostBuffer, nullptr, Access::HostWrite);
  g.add_pass("host-peek", [&](PassBuilder& b) {
    b.read(x, Access::HostRead);
    return noop();
  });
  g.add_pass("host-poke", [&](PassBuilder& b) {
    b.write(x, Access::HostWrite);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 2u);
  problem_with(problems, {"host-peek", "\"staging\"", "host-read", "outside the graph"});
  problem_with(problems, {"host-poke", "\"staging\"", "host-write", "outside the graph"});
}

TEST(RenderGraphValidation, ExportOfAnUnwrittenTransientIsAProblem) {
  Graph g;
  g.add_pass("creator", [&](PassBuilder& b) {
    g.export_resource(b.create("never-written", kImage));
    return noop();
  });
  problem_with(compile_problems(g), {"export", "\"never-written\"@0", "no contents"});
}

TEST(RenderGraphValidation, HostReadExportNeedsAHostVisibleTransientBuffer) {
  Graph g;
  const BufferHandle imported = g.import("imported-device-local", kBuffer, nullptr);
  g.add_pass("produce", [&](PassBuilder& b) {
    g.export_resource(b.write(b.create("device-local", kBuffer)), Access::HostRead);
    g.export_resource(b.write(b.create("host-visible", kHostBuffer)), Access::HostRead);
    g.export_resource(b.write(imported, Access::TransferWrite), Access::HostRead);
    return noop();
  });
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);  // imports are the executor's business; host-visible is fine
  problem_with(problems, {"\"device-local\"", "host-read", "host_visible"});
}

TEST(RenderGraphValidation, ExportOverwrittenByALaterLivePassIsAProblem) {
  Graph g;
  BufferHandle x1;
  g.add_pass("fill", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("clobber", [&](PassBuilder& b) {
    b.write(x1);
    g.export_resource(b.write(b.create("other", kBuffer)), Access::StorageRead);
    return noop();
  });
  g.export_resource(x1, Access::StorageRead);
  problem_with(compile_problems(g), {"export", "\"x\"@1", "clobber", "overwritten"});
}

TEST(RenderGraphValidation, ExportingTwiceWithDifferentVersionsIsAProblem) {
  Graph g;
  BufferHandle x1, x2;
  g.add_pass("a", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kBuffer));
    x2 = b.write(x1);
    return noop();
  });
  g.export_resource(x2, Access::StorageRead);
  g.export_resource(x2, Access::StorageRead);  // identical: harmless
  g.export_resource(x1, Access::HostRead);
  const std::vector<std::string> problems = compile_problems(g);
  ASSERT_EQ(problems.size(), 1u);
  problem_with(problems, {"\"x\"", "exported twice"});
}

TEST(RenderGraphValidation, AllProblemsAreReportedAtOnce) {
  Graph g;
  const BufferHandle in = g.import("in", kBuffer, nullptr);
  g.add_pass("dup", [&](PassBuilder&) { return noop(); });
  g.add_pass("dup", [&](PassBuilder& b) {
    b.create("in", kBuffer);            // duplicate resource name
    b.read(in, Access::TransferWrite);  // not a read
    b.read(b.create("unwritten", kBuffer));
    return noop();
  });
  Graph other;
  g.export_resource(other.import("foreign", kBuffer, nullptr));
  const std::vector<std::string> problems = compile_problems(g);
  EXPECT_EQ(problems.size(), 5u);
  problem_with(problems, {"\"dup\"", "same name"});
  problem_with(problems, {"\"in\"", "already exists"});
  problem_with(problems, {"\"dup\"", "\"in\"@0", "not a read"});
  problem_with(problems, {"\"dup\"", "\"unwritten\"@0", "no pass writes"});
  problem_with(problems, {"export", "stale"});
  try {
    g.compile();
    FAIL() << "compile() must keep failing while the problems remain";
  } catch (const GraphError& e) {
    const std::string what = e.what();
    EXPECT_EQ(what.rfind("render graph: 5 problem(s):\n", 0), 0u) << what;
    for (const std::string& p : e.problems()) EXPECT_TRUE(contains(what, p));
  }
}

// ---------------------------------------------------------------------------------------------
// Compile lifecycle

TEST(RenderGraphLifecycle, CompiledThrowsUntilACompileSucceeds) {
  Graph g;
  EXPECT_THROW(g.compiled(), Error);
  EXPECT_THROW(g.dump_text(), Error);
  EXPECT_THROW(g.is_culled("anything"), Error);
  BufferHandle x;
  g.add_pass("fill", [&](PassBuilder& b) {
    x = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.export_resource(x, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(&g.compiled(), &c);
  EXPECT_THROW(g.is_culled("no-such-pass"), Error);
}

TEST(RenderGraphLifecycle, RecompileAfterAddingPassesSeesThem) {
  Graph g;
  BufferHandle x;
  g.add_pass("fill", [&](PassBuilder& b) {
    x = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.export_resource(x, Access::StorageRead);
  EXPECT_EQ(g.compile().order.size(), 1u);
  g.add_pass("more", [&](PassBuilder& b) {
    b.read(x);
    g.export_resource(b.write(b.create("y", kBuffer)), Access::StorageRead);
    return noop();
  });
  EXPECT_EQ(order_names(g, g.compile()), (std::vector<std::string>{"fill", "more"}));
  EXPECT_EQ(order_names(g, g.compile()), (std::vector<std::string>{"fill", "more"}));
}

TEST(RenderGraphLifecycle, FailedCompileDropsTheEarlierResult) {
  Graph g;
  BufferHandle x;
  g.add_pass("fill", [&](PassBuilder& b) {
    x = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.export_resource(x, Access::StorageRead);
  g.compile();
  g.add_pass("fill", [&](PassBuilder&) { return noop(); });  // duplicate name
  EXPECT_THROW(g.compile(), GraphError);
  EXPECT_THROW(g.compiled(), Error);
  g.reset();
  EXPECT_TRUE(g.compile().order.empty());  // an empty graph compiles to nothing
}

TEST(RenderGraphLifecycle, FindPassReturnsIndexOrMinusOne) {
  Graph g;
  g.add_pass("zero", [&](PassBuilder&) { return noop(); });
  g.add_pass("one", [&](PassBuilder&) { return noop(); });
  EXPECT_EQ(g.find_pass("zero"), 0);
  EXPECT_EQ(g.find_pass("one"), 1);
  EXPECT_EQ(g.find_pass("two"), -1);
  EXPECT_TRUE(static_cast<bool>(g.passes()[1].execute));
}

TEST(RenderGraphLifecycle, EveryGraphAndEveryResetGetsANewId) {
  Graph a;
  Graph b;
  const uint32_t before = a.id();
  EXPECT_NE(a.id(), b.id());
  EXPECT_NE(a.id(), 0u);  // 0 is the id of default-constructed handles
  a.reset();
  EXPECT_NE(a.id(), before);
  EXPECT_NE(a.id(), b.id());
}

// ---------------------------------------------------------------------------------------------
// Lifetimes and physical slots

TEST(RenderGraphLifetimes, LifetimesSpanFirstToLastLivePassAndExportsLiveToTheEnd) {
  Graph g;
  BufferHandle a, out;
  g.add_pass("make-a", [&](PassBuilder& b) {
    a = b.write(b.create("a", kBuffer));
    return noop();
  });
  g.add_pass("idle", [&](PassBuilder& b) {
    g.export_resource(b.write(b.create("side", kHostBuffer)), Access::StorageRead);
    return noop();
  });
  g.add_pass("use-a", [&](PassBuilder& b) {
    b.read(a);
    out = b.write(b.create("out", kHostBuffer));
    return noop();
  });
  g.export_resource(out, Access::HostRead);
  const CompiledGraph& c = g.compile();
  ASSERT_EQ(c.order.size(), 3u);
  EXPECT_EQ(c.lifetimes[a.index].first, 0);
  EXPECT_EQ(c.lifetimes[a.index].last, 2);
  EXPECT_EQ(c.lifetimes[out.index].first, 2);
  EXPECT_EQ(c.lifetimes[out.index].last, 3);  // exported: order.size()
  expect_consistent(g, c);
}

// Two transient images of one description: "a" used by passes 0-1, "b" by passes 2-3.
struct AliasingFrame {
  Graph g;
  ImageHandle a, b;
  explicit AliasingFrame(const ImageDesc& desc_b) {
    g.add_pass("write-a", [&](PassBuilder& pb) {
      a = pb.write(pb.create("image-a", kImage));
      return noop();
    });
    g.add_pass("read-a", [&](PassBuilder& pb) {
      pb.read(a);
      g.export_resource(pb.write(pb.create("result-a", kBuffer)), Access::StorageRead);
      return noop();
    });
    g.add_pass("write-b", [&](PassBuilder& pb) {
      b = pb.write(pb.create("image-b", desc_b));
      return noop();
    });
    g.add_pass("read-b", [&](PassBuilder& pb) {
      pb.read(b, Access::SampledRead);
      g.export_resource(pb.write(pb.create("result-b", kBuffer)), Access::StorageRead);
      return noop();
    });
  }
};

TEST(RenderGraphAliasing, EqualImagesWithDisjointLifetimesShareASlot) {
  AliasingFrame f(kImage);
  const CompiledGraph& c = f.g.compile();
  ASSERT_EQ(order_names(f.g, c),
            (std::vector<std::string>{"write-a", "read-a", "write-b", "read-b"}));
  ASSERT_GE(c.slot_of[f.a.index], 0);
  EXPECT_EQ(c.slot_of[f.a.index], c.slot_of[f.b.index]);
  const PhysicalSlot& slot = c.slots[static_cast<size_t>(c.slot_of[f.a.index])];
  EXPECT_EQ(slot.occupants, (std::vector<uint32_t>{f.a.index, f.b.index}));
  EXPECT_EQ(slot.kind, ResourceKind::Image);
  EXPECT_EQ(slot.image, kImage);
  EXPECT_EQ(slot.usage, Access::StorageWrite | Access::StorageRead | Access::SampledRead);
  // The first barrier of the new occupant waits for all the old one did and discards it.
  const Barrier* handover = barrier_on(compiled_pass(f.g, c, "write-b"), f.b.index);
  ASSERT_NE(handover, nullptr);
  EXPECT_EQ(handover->src, Access::StorageWrite | Access::StorageRead);
  EXPECT_EQ(handover->dst, Access::StorageWrite);
  EXPECT_EQ(handover->physical, c.slot_of[f.a.index]);
  EXPECT_TRUE(handover->discard);
  EXPECT_TRUE(handover->memory);
  expect_consistent(f.g, c);
}

TEST(RenderGraphAliasing, DifferentDescriptionsDoNotShare) {
  AliasingFrame f(ImageDesc{64, 32, ImageFormat::R32F});
  const CompiledGraph& c = f.g.compile();
  EXPECT_NE(c.slot_of[f.a.index], c.slot_of[f.b.index]);
  AliasingFrame g(ImageDesc{64, 33, ImageFormat::RGBA16F});
  const CompiledGraph& c2 = g.g.compile();
  EXPECT_NE(c2.slot_of[g.a.index], c2.slot_of[g.b.index]);
  // The new image's first barrier is a brand-new slot's: nothing to wait for, but a discard.
  const Barrier* first = barrier_on(compiled_pass(g.g, c2, "write-b"), g.b.index);
  ASSERT_NE(first, nullptr);
  EXPECT_EQ(first->src, Access::None);
  EXPECT_TRUE(first->discard);
  expect_consistent(g.g, c2);
}

TEST(RenderGraphAliasing, OverlappingLifetimesDoNotShare) {
  Graph g;
  ImageHandle a, b;
  g.add_pass("write-a", [&](PassBuilder& pb) {
    a = pb.write(pb.create("image-a", kImage));
    return noop();
  });
  g.add_pass("write-b", [&](PassBuilder& pb) {
    b = pb.write(pb.create("image-b", kImage));
    return noop();
  });
  g.add_pass("read-both", [&](PassBuilder& pb) {
    pb.read(a);
    pb.read(b);
    g.export_resource(pb.write(pb.create("result", kBuffer)), Access::StorageRead);
    return noop();
  });
  const CompiledGraph& c = g.compile();
  EXPECT_NE(c.slot_of[a.index], c.slot_of[b.index]);
  EXPECT_EQ(c.slots.size(), 3u);
  expect_consistent(g, c);
}

TEST(RenderGraphAliasing, LifetimesTouchingInOnePassDoNotShare) {
  // "a" ends in the pass where "b" begins: both are needed at once.
  Graph g;
  ImageHandle a, b;
  g.add_pass("write-a", [&](PassBuilder& pb) {
    a = pb.write(pb.create("image-a", kImage));
    return noop();
  });
  g.add_pass("a-to-b", [&](PassBuilder& pb) {
    pb.read(a);
    b = pb.write(pb.create("image-b", kImage));
    return noop();
  });
  g.export_resource(b);
  const CompiledGraph& c = g.compile();
  EXPECT_NE(c.slot_of[a.index], c.slot_of[b.index]);
}

TEST(RenderGraphAliasing, ExportedTransientIsNeverReused) {
  Graph g;
  BufferHandle a;
  g.add_pass("write-a", [&](PassBuilder& pb) {
    a = pb.write(pb.create("exported-a", kBuffer));
    return noop();
  });
  BufferHandle later;
  g.add_pass("write-later", [&](PassBuilder& pb) {
    later = pb.write(pb.create("later", kBuffer));
    return noop();
  });
  g.export_resource(a, Access::StorageRead);
  g.export_resource(later, Access::TransferRead);
  const CompiledGraph& c = g.compile();
  EXPECT_NE(c.slot_of[a.index], c.slot_of[later.index]);
  EXPECT_EQ(c.slots[static_cast<size_t>(c.slot_of[later.index])].usage,
            Access::StorageWrite | Access::TransferRead);
}

TEST(RenderGraphAliasing, BufferHandoverWaitsForThePreviousOccupant) {
  Graph g;
  BufferHandle a, b;
  g.add_pass("write-a", [&](PassBuilder& pb) {
    a = pb.write(pb.create("buffer-a", kBuffer), Access::TransferWrite);
    return noop();
  });
  g.add_pass("read-a", [&](PassBuilder& pb) {
    pb.read(a, Access::UniformRead);
    g.export_resource(pb.write(pb.create("result-a", kHostBuffer)), Access::StorageRead);
    return noop();
  });
  g.add_pass("write-b", [&](PassBuilder& pb) {
    b = pb.write(pb.create("buffer-b", kBuffer));
    g.export_resource(b, Access::StorageRead);
    return noop();
  });
  const CompiledGraph& c = g.compile();
  ASSERT_EQ(c.slot_of[a.index], c.slot_of[b.index]);
  EXPECT_EQ(barrier_on(compiled_pass(g, c, "write-a"), a.index), nullptr);  // brand-new buffer
  const Barrier* handover = barrier_on(compiled_pass(g, c, "write-b"), b.index);
  ASSERT_NE(handover, nullptr);
  EXPECT_EQ(handover->src, Access::TransferWrite | Access::UniformRead);
  EXPECT_EQ(handover->dst, Access::StorageWrite);
  EXPECT_TRUE(handover->memory);
  EXPECT_FALSE(handover->discard);  // buffers have no layout to discard
}

// ---------------------------------------------------------------------------------------------
// Barriers

// write -> read(access1) -> read(access2) on one transient buffer; all exported via a sink.
struct ReadersFrame {
  Graph g;
  BufferHandle x;
  ReadersFrame(Access first_read, Access second_read) {
    g.add_pass("write", [&](PassBuilder& b) {
      x = b.write(b.create("x", kBuffer));
      return noop();
    });
    g.add_pass("reader-1", [&, first_read](PassBuilder& b) {
      b.read(x, first_read);
      g.export_resource(b.write(b.create("out-1", kHostBuffer)), Access::StorageRead);
      return noop();
    });
    g.add_pass("reader-2", [&, second_read](PassBuilder& b) {
      b.read(x, second_read);
      g.export_resource(b.write(b.create("out-2", kHostBuffer)), Access::StorageRead);
      return noop();
    });
  }
};

TEST(RenderGraphBarriers, ReadAfterWriteGetsAMemoryBarrier) {
  ReadersFrame f(Access::StorageRead, Access::StorageRead);
  const CompiledGraph& c = f.g.compile();
  EXPECT_TRUE(compiled_pass(f.g, c, "write").barriers.empty());  // brand-new buffer
  const Barrier* raw = barrier_on(compiled_pass(f.g, c, "reader-1"), f.x.index);
  ASSERT_NE(raw, nullptr);
  EXPECT_EQ(raw->kind, ResourceKind::Buffer);
  EXPECT_EQ(raw->src, Access::StorageWrite);
  EXPECT_EQ(raw->dst, Access::StorageRead);
  EXPECT_TRUE(raw->memory);
  EXPECT_FALSE(raw->discard);
  EXPECT_EQ(raw->physical, c.slot_of[f.x.index]);
}

TEST(RenderGraphBarriers, SecondReaderWithTheSameAccessGetsNoBarrier) {
  ReadersFrame f(Access::StorageRead, Access::StorageRead);
  const CompiledGraph& c = f.g.compile();
  EXPECT_NE(barrier_on(compiled_pass(f.g, c, "reader-1"), f.x.index), nullptr);
  EXPECT_EQ(barrier_on(compiled_pass(f.g, c, "reader-2"), f.x.index), nullptr);
}

TEST(RenderGraphBarriers, ReaderWithANewReadAccessGetsItsOwnBarrier) {
  ReadersFrame f(Access::StorageRead, Access::TransferRead);
  const CompiledGraph& c = f.g.compile();
  const Barrier* second = barrier_on(compiled_pass(f.g, c, "reader-2"), f.x.index);
  ASSERT_NE(second, nullptr);
  EXPECT_EQ(second->src, Access::StorageWrite);
  EXPECT_EQ(second->dst, Access::TransferRead);
  EXPECT_TRUE(second->memory);
}

TEST(RenderGraphBarriers, WriteAfterReadIsAnExecutionDependencyOnly) {
  Graph g;
  BufferHandle x1, x2;
  g.add_pass("write", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("read", [&](PassBuilder& b) {
    b.read(x1, Access::UniformRead);
    g.export_resource(b.write(b.create("out", kBuffer)), Access::StorageRead);
    return noop();
  });
  g.add_pass("rewrite", [&](PassBuilder& b) {
    x2 = b.write(x1, Access::TransferWrite);
    return noop();
  });
  g.export_resource(x2, Access::TransferRead);
  const CompiledGraph& c = g.compile();
  const Barrier* war = barrier_on(compiled_pass(g, c, "rewrite"), x1.index);
  ASSERT_NE(war, nullptr);
  EXPECT_EQ(war->src, Access::UniformRead);
  EXPECT_EQ(war->dst, Access::TransferWrite);
  EXPECT_FALSE(war->memory);
  // After the rewrite, the export's transfer read waits for the transfer write.
  const Barrier* final_barrier = final_barrier_on(c, x1.index);
  ASSERT_NE(final_barrier, nullptr);
  EXPECT_EQ(final_barrier->src, Access::TransferWrite);
  EXPECT_EQ(final_barrier->dst, Access::TransferRead);
  EXPECT_TRUE(final_barrier->memory);
}

TEST(RenderGraphBarriers, WriteAfterWriteGetsAMemoryBarrier) {
  Graph g;
  ImageHandle x1, x2;
  g.add_pass("clear", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kImage), Access::TransferWrite);
    return noop();
  });
  g.add_pass("splat", [&](PassBuilder& b) {
    x2 = b.write(x1);
    return noop();
  });
  g.export_resource(x2);
  const CompiledGraph& c = g.compile();
  const Barrier* waw = barrier_on(compiled_pass(g, c, "splat"), x1.index);
  ASSERT_NE(waw, nullptr);
  EXPECT_EQ(waw->src, Access::TransferWrite);
  EXPECT_EQ(waw->dst, Access::StorageWrite);
  EXPECT_TRUE(waw->memory);
  EXPECT_FALSE(waw->discard);  // the splat keeps what the clear wrote
}

TEST(RenderGraphBarriers, ReadModifyWriteIsNotVisibleToTheNextReaderWithoutABarrier) {
  // A pass's own reads do not make its writes visible to later passes.
  Graph g;
  BufferHandle x1, x2;
  g.add_pass("fill", [&](PassBuilder& b) {
    x1 = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("modify", [&](PassBuilder& b) {
    x2 = b.write(x1, Access::StorageReadWrite);
    return noop();
  });
  g.add_pass("consume", [&](PassBuilder& b) {
    b.read(x2);
    g.export_resource(b.write(b.create("out", kBuffer)), Access::StorageRead);
    return noop();
  });
  g.add_pass("overwrite", [&](PassBuilder& b) {
    b.write(x2);
    return noop();
  });
  const CompiledGraph& c = g.compile();
  EXPECT_TRUE(g.is_culled("overwrite"));
  const Barrier* rmw = barrier_on(compiled_pass(g, c, "modify"), x1.index);
  ASSERT_NE(rmw, nullptr);
  EXPECT_EQ(rmw->src, Access::StorageWrite);
  EXPECT_EQ(rmw->dst, Access::StorageReadWrite);
  EXPECT_TRUE(rmw->memory);
  const Barrier* raw = barrier_on(compiled_pass(g, c, "consume"), x1.index);
  ASSERT_NE(raw, nullptr);
  EXPECT_EQ(raw->src, Access::StorageWrite);
  EXPECT_TRUE(raw->memory);
}

TEST(RenderGraphLayouts, CopiesUseTransferLayoutsAndShadersGeneral) {
  EXPECT_EQ(layout_for(Access::TransferRead), ImageLayout::TransferSrc);
  EXPECT_EQ(layout_for(Access::TransferWrite), ImageLayout::TransferDst);
  EXPECT_EQ(layout_for(Access::StorageRead), ImageLayout::General);
  EXPECT_EQ(layout_for(Access::StorageReadWrite), ImageLayout::General);
  EXPECT_EQ(layout_for(Access::TransferRead | Access::TransferWrite), ImageLayout::General);
}

TEST(RenderGraphLayouts, AlternatingReadKindsTransitionEveryTime) {
  // write (general) -> copy out (transfer-src) -> shader read (general) -> copy out again: the
  // last copy finds the write already visible to transfer reads, but the image is in GENERAL
  // again, so it still needs a transition, which must wait for the shader read before it.
  Graph g;
  ImageHandle img;
  BufferHandle out1, out2, out3;
  g.add_pass("write", [&](PassBuilder& b) {
    img = b.write(b.create("image", kImage));
    return noop();
  });
  auto copy = [&](const char* name, BufferHandle& out) {
    g.add_pass(name, [&](PassBuilder& b) {
      b.read(img, Access::TransferRead);
      out = b.write(b.create(std::string(name) + "-out", kHostBuffer), Access::TransferWrite);
      return noop();
    });
    g.export_resource(out, Access::HostRead);
  };
  copy("copy-1", out1);
  g.add_pass("shade", [&](PassBuilder& b) {
    b.read(img, Access::StorageRead);
    out2 = b.write(b.create("shade-out", kBuffer));
    return noop();
  });
  g.export_resource(out2, Access::StorageRead);
  copy("copy-2", out3);
  const CompiledGraph& c = g.compile();

  const Barrier* w = barrier_on(compiled_pass(g, c, "write"), img.index);
  ASSERT_TRUE(w);
  EXPECT_EQ(w->old_layout, ImageLayout::Undefined);
  EXPECT_EQ(w->new_layout, ImageLayout::General);

  const Barrier* c1 = barrier_on(compiled_pass(g, c, "copy-1"), img.index);
  ASSERT_TRUE(c1);
  EXPECT_EQ(c1->old_layout, ImageLayout::General);
  EXPECT_EQ(c1->new_layout, ImageLayout::TransferSrc);
  EXPECT_EQ(c1->src, Access::StorageWrite);
  EXPECT_TRUE(c1->memory);

  const Barrier* sh = barrier_on(compiled_pass(g, c, "shade"), img.index);
  ASSERT_TRUE(sh);
  EXPECT_EQ(sh->old_layout, ImageLayout::TransferSrc);
  EXPECT_EQ(sh->new_layout, ImageLayout::General);
  EXPECT_TRUE(any(sh->src & Access::TransferRead)) << to_string(sh->src);

  const Barrier* c2 = barrier_on(compiled_pass(g, c, "copy-2"), img.index);
  ASSERT_TRUE(c2) << "a layout change alone must make a barrier";
  EXPECT_EQ(c2->old_layout, ImageLayout::General);
  EXPECT_EQ(c2->new_layout, ImageLayout::TransferSrc);
  EXPECT_TRUE(any(c2->src & Access::StorageRead)) << to_string(c2->src);
}

TEST(RenderGraphLayouts, ExportedImageEndsInTheLayoutOfItsExportAccess) {
  Graph g;
  ImageHandle img;
  BufferHandle out;
  g.add_pass("write", [&](PassBuilder& b) {
    img = b.write(b.create("image", kImage));
    return noop();
  });
  g.add_pass("copy", [&](PassBuilder& b) {
    b.read(img, Access::TransferRead);
    out = b.write(b.create("copy-out", kHostBuffer), Access::TransferWrite);
    return noop();
  });
  g.export_resource(out, Access::HostRead);
  g.export_resource(img, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  const Barrier* f = final_barrier_on(c, img.index);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->old_layout, ImageLayout::TransferSrc);
  EXPECT_EQ(f->new_layout, ImageLayout::General);
}

TEST(RenderGraphLayouts, ImportedImageStartsInTheLayoutOfItsLastAccess) {
  Graph g;
  ImageHandle img = g.import("persistent", kImage, nullptr, Access::TransferRead);
  BufferHandle out;
  g.add_pass("shade", [&](PassBuilder& b) {
    b.read(img, Access::StorageRead);
    out = b.write(b.create("shade-out", kBuffer));
    return noop();
  });
  g.export_resource(out, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  const Barrier* b = barrier_on(compiled_pass(g, c, "shade"), img.index);
  ASSERT_TRUE(b);
  EXPECT_FALSE(b->discard);
  EXPECT_EQ(b->old_layout, ImageLayout::TransferSrc);
  EXPECT_EQ(b->new_layout, ImageLayout::General);
}

TEST(RenderGraphBarriers, FirstImageUseDiscardsItsContents) {
  Graph g;
  ImageHandle img;
  BufferHandle buf;
  g.add_pass("first-use", [&](PassBuilder& b) {
    img = b.write(b.create("image", kImage));
    buf = b.write(b.create("buffer", kBuffer));
    return noop();
  });
  g.export_resource(img);
  g.export_resource(buf, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  const CompiledPass& cp = compiled_pass(g, c, "first-use");
  ASSERT_EQ(cp.barriers.size(), 1u);  // the buffer needs none
  const Barrier& b = cp.barriers[0];
  EXPECT_EQ(b.resource, img.index);
  EXPECT_EQ(b.kind, ResourceKind::Image);
  EXPECT_EQ(b.src, Access::None);
  EXPECT_EQ(b.dst, Access::StorageWrite);
  EXPECT_TRUE(b.discard);
  EXPECT_FALSE(b.memory);
  EXPECT_EQ(b.physical, c.slot_of[img.index]);
  // Both exports were written and are read by storage reads (image) and storage reads (buffer).
  EXPECT_EQ(c.final_barriers.size(), 2u);
  for (const Barrier& f : c.final_barriers) {
    EXPECT_EQ(f.src, Access::StorageWrite);
    EXPECT_EQ(f.dst, Access::StorageRead);
    EXPECT_TRUE(f.memory);
  }
}

TEST(RenderGraphBarriers, ImportedHostWrittenBufferGetsABarrierFromHostWrite) {
  Graph g;
  const BufferHandle staging = g.import("upload-staging", kHostBuffer, nullptr, Access::HostWrite);
  BufferHandle scene;
  g.add_pass("upload", [&](PassBuilder& b) {
    b.read(staging, Access::TransferRead);
    scene = b.write(b.create("scene", kBuffer), Access::TransferWrite);
    return noop();
  });
  g.export_resource(scene, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  const Barrier* host = barrier_on(compiled_pass(g, c, "upload"), staging.index);
  ASSERT_NE(host, nullptr);
  EXPECT_EQ(host->src, Access::HostWrite);
  EXPECT_EQ(host->dst, Access::TransferRead);
  EXPECT_TRUE(host->memory);
  EXPECT_EQ(host->physical, -1);
  EXPECT_FALSE(host->discard);
}

TEST(RenderGraphBarriers, ImportedImageKeepsItsContentsUnlessNeverAccessed) {
  Graph g;
  const ImageHandle kept = g.import("history", kImage, nullptr, Access::StorageWrite);
  const ImageHandle fresh = g.import("fresh-target", kImage, nullptr, Access::None);
  const ImageHandle read_only = g.import("lut", kImage, nullptr, Access::SampledRead);
  g.add_pass("use-imports", [&](PassBuilder& b) {
    b.read(kept);
    b.read(read_only, Access::SampledRead);
    g.export_resource(b.write(fresh));
    return noop();
  });
  const CompiledGraph& c = g.compile();
  const CompiledPass& cp = compiled_pass(g, c, "use-imports");
  const Barrier* history = barrier_on(cp, kept.index);
  ASSERT_NE(history, nullptr);
  EXPECT_EQ(history->src, Access::StorageWrite);
  EXPECT_EQ(history->dst, Access::StorageRead);
  EXPECT_FALSE(history->discard);
  EXPECT_EQ(history->physical, -1);
  const Barrier* target = barrier_on(cp, fresh.index);
  ASSERT_NE(target, nullptr);
  EXPECT_EQ(target->src, Access::None);
  EXPECT_TRUE(target->discard);
  EXPECT_EQ(barrier_on(cp, read_only.index), nullptr);  // read after read: nothing to wait for
}

TEST(RenderGraphBarriers, FinalBarrierToHostReadAfterTransferWrite) {
  Graph g;
  const BufferHandle readback = g.import("readback", kHostBuffer, nullptr);
  BufferHandle result;
  g.add_pass("copy-out", [&](PassBuilder& b) {
    result = b.write(readback, Access::TransferWrite);
    return noop();
  });
  g.export_resource(result, Access::HostRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(barrier_on(compiled_pass(g, c, "copy-out"), readback.index), nullptr);
  ASSERT_EQ(c.final_barriers.size(), 1u);
  const Barrier& f = c.final_barriers[0];
  EXPECT_EQ(f.resource, readback.index);
  EXPECT_EQ(f.src, Access::TransferWrite);
  EXPECT_EQ(f.dst, Access::HostRead);
  EXPECT_TRUE(f.memory);
  EXPECT_EQ(f.physical, -1);
}

TEST(RenderGraphBarriers, ExportAlreadyVisibleToItsAccessNeedsNoFinalBarrier) {
  Graph g;
  BufferHandle x;
  g.add_pass("write", [&](PassBuilder& b) {
    x = b.write(b.create("x", kBuffer));
    return noop();
  });
  g.add_pass("read", [&](PassBuilder& b) {
    b.read(x);
    g.export_resource(b.write(b.create("y", kBuffer)), Access::UniformRead);
    return noop();
  });
  g.export_resource(x, Access::StorageRead);
  const CompiledGraph& c = g.compile();
  EXPECT_EQ(final_barrier_on(c, x.index), nullptr);
  const Barrier* y = final_barrier_on(c, 1);
  ASSERT_NE(y, nullptr);
  EXPECT_EQ(y->dst, Access::UniformRead);
}

// ---------------------------------------------------------------------------------------------
// Dumps

TEST(RenderGraphDump, GraphvizMentionsEveryPassAndDashesCulledOnes) {
  Graph g;
  ImageHandle hdr;
  g.add_pass("shade", [&](PassBuilder& b) {
    hdr = b.write(b.create("hdr", kOtherImage));
    return noop();
  });
  g.add_pass("tonemap-preview", [&](PassBuilder& b) {
    b.read(hdr);
    b.write(b.create("preview", kImage));
    return noop();
  });
  g.add_pass("quote\"name", [&](PassBuilder&) { return noop(); });
  g.export_resource(hdr);
  g.compile();
  const std::string dot = g.dump_graphviz();
  EXPECT_EQ(dot.rfind("digraph", 0), 0u) << dot;
  EXPECT_TRUE(contains(dot, "label=\"shade\"")) << dot;
  EXPECT_TRUE(contains(dot, "tonemap-preview")) << dot;
  EXPECT_TRUE(contains(dot, "quote\\\"name")) << dot;  // escaped for dot
  EXPECT_TRUE(contains(dot, "style=dashed")) << dot;
  EXPECT_TRUE(contains(dot, "hdr@1")) << dot;
  EXPECT_TRUE(contains(dot, "p0 -> r0v1")) << dot;  // shade writes hdr@1
  EXPECT_TRUE(contains(dot, "r0v1 -> p1")) << dot;  // tonemap-preview reads it
  EXPECT_EQ(dot.back(), '\n');
  EXPECT_TRUE(contains(dot, "}\n"));
}

TEST(RenderGraphDump, TextDumpListsOrderAccessesBarriersAndResources) {
  Graph g;
  const BufferHandle staging = g.import("staging", kHostBuffer, nullptr, Access::HostWrite);
  ImageHandle img;
  g.add_pass("upload", [&](PassBuilder& b) {
    b.read(staging, Access::TransferRead);
    img = b.write(b.create("target", kImage), Access::TransferWrite);
    return noop();
  });
  g.export_resource(img, Access::SampledRead);
  g.compile();
  const std::string text = g.dump_text();
  EXPECT_TRUE(contains(text, "0. upload")) << text;
  EXPECT_TRUE(contains(text, "read  buffer \"staging\"@0 transfer-read")) << text;
  EXPECT_TRUE(contains(text, "write image \"target\"@0 -> @1 transfer-write")) << text;
  EXPECT_TRUE(contains(text, "host-write -> transfer-read, memory")) << text;
  EXPECT_TRUE(contains(text, "none -> transfer-write, execution only, discard")) << text;
  EXPECT_TRUE(contains(text, "transfer-write -> sampled-read, memory")) << text;  // final
  EXPECT_TRUE(contains(text, "culled passes:\n  none")) << text;
  EXPECT_TRUE(contains(text, "image \"target\" 64x32 rgba16f: transient, exported @1 as sampled-read"))
      << text;
  EXPECT_TRUE(contains(text, "lifetime [0, 1], slot 0")) << text;
  EXPECT_TRUE(contains(text, "imported (last access host-write)")) << text;
  EXPECT_TRUE(contains(text, "slot 0: image 64x32 rgba16f")) << text;
}

// ---------------------------------------------------------------------------------------------
// A frame of the renderer's shape: upload, G-buffer, spherical-Gaussian direct lighting,
// indirect gather, composite and readback, plus a debug preview that nothing exports.

TEST(RenderGraphFrame, RealisticFrameOrdersCullsAliasesAndSynchronises) {
  Graph g;
  constexpr uint32_t kW = 320, kH = 180;
  const BufferHandle staging = g.import("scene-staging", BufferDesc{1 << 20, true}, nullptr,
                                        Access::HostWrite);
  const BufferHandle env_sg = g.import("env-sg", BufferDesc{4096, false}, nullptr, Access::StorageRead);
  const BufferHandle readback = g.import("readback", BufferDesc{kW * kH * 16, true}, nullptr);
  BufferHandle scene;
  ImageHandle normal, albedo, direct, indirect, hdr;
  g.add_pass("upload", [&](PassBuilder& b) {
    b.read(staging, Access::TransferRead);
    scene = b.write(b.create("scene", BufferDesc{1 << 20, false}), Access::TransferWrite);
    return noop();
  });
  g.add_pass("gbuffer", [&](PassBuilder& b) {
    b.read(scene);
    normal = b.write(b.create("gbuffer-normal", ImageDesc{kW, kH, ImageFormat::RGBA16F}));
    albedo = b.write(b.create("gbuffer-albedo", ImageDesc{kW, kH, ImageFormat::RGBA8}));
    return noop();
  });
  g.add_pass("sg-direct", [&](PassBuilder& b) {
    b.read(scene);
    b.read(env_sg, Access::UniformRead);
    b.read(normal);
    b.read(albedo);
    direct = b.write(b.create("direct", ImageDesc{kW, kH, ImageFormat::RGBA32F}));
    return noop();
  });
  g.add_pass("indirect-gather", [&](PassBuilder& b) {
    b.read(scene);
    b.read(normal, Access::SampledRead);
    b.read(direct);
    indirect = b.write(b.create("indirect", ImageDesc{kW, kH, ImageFormat::RGBA32F}));
    return noop();
  });
  g.add_pass("composite", [&](PassBuilder& b) {
    b.read(direct);
    b.read(indirect);
    b.read(albedo);
    hdr = b.write(b.create("hdr", ImageDesc{kW, kH, ImageFormat::RGBA32F}));
    return noop();
  });
  g.add_pass("tonemap-preview", [&](PassBuilder& b) {
    b.read(hdr);
    b.write(b.create("preview", ImageDesc{kW, kH, ImageFormat::RGBA8}));
    return noop();
  });
  g.add_pass("readback", [&](PassBuilder& b) {
    b.read(hdr, Access::TransferRead);
    g.export_resource(b.write(readback, Access::TransferWrite), Access::HostRead);
    return noop();
  });

  const CompiledGraph& c = g.compile();
  EXPECT_EQ(order_names(g, c), (std::vector<std::string>{"upload", "gbuffer", "sg-direct",
                                                         "indirect-gather", "composite",
                                                         "readback"}));
  EXPECT_EQ(culled_names(g, c), (std::vector<std::string>{"tonemap-preview"}));
  EXPECT_TRUE(contains(g.dump_text(), "culled: tonemap-preview"));
  expect_consistent(g, c);

  // Imports live outside the slots; the preview is used by no live pass.
  EXPECT_EQ(c.slot_of[staging.index], -1);
  EXPECT_EQ(c.slot_of[env_sg.index], -1);
  EXPECT_EQ(c.slot_of[readback.index], -1);
  EXPECT_EQ(c.slot_of[g.resources().size() - 1], -1);
  EXPECT_EQ(g.resources().back().name, "preview");

  // The normal buffer dies in indirect-gather (3); hdr (RGBA32F) is born in composite (4) and
  // direct dies there too, so nothing of equal description is free for hdr: a slot of its own.
  EXPECT_EQ(c.lifetimes[normal.index].first, 1);
  EXPECT_EQ(c.lifetimes[normal.index].last, 3);
  EXPECT_EQ(c.lifetimes[hdr.index].first, 4);
  EXPECT_EQ(c.lifetimes[hdr.index].last, 5);
  EXPECT_EQ(c.lifetimes[readback.index].last, static_cast<int32_t>(c.order.size()));
  EXPECT_NE(c.slot_of[hdr.index], c.slot_of[direct.index]);
  EXPECT_NE(c.slot_of[direct.index], c.slot_of[indirect.index]);

  // The upload waits for the host's write to the staging buffer.
  const Barrier* host = barrier_on(compiled_pass(g, c, "upload"), staging.index);
  ASSERT_NE(host, nullptr);
  EXPECT_EQ(host->src, Access::HostWrite);
  EXPECT_TRUE(host->memory);
  // The G-buffer waits for the copy into the scene buffer; later readers of it do not.
  const Barrier* scene_ready = barrier_on(compiled_pass(g, c, "gbuffer"), scene.index);
  ASSERT_NE(scene_ready, nullptr);
  EXPECT_EQ(scene_ready->src, Access::TransferWrite);
  EXPECT_EQ(scene_ready->dst, Access::StorageRead);
  EXPECT_EQ(barrier_on(compiled_pass(g, c, "sg-direct"), scene.index), nullptr);
  EXPECT_EQ(barrier_on(compiled_pass(g, c, "indirect-gather"), scene.index), nullptr);
  // The environment is only read: no barrier on it.
  EXPECT_EQ(barrier_on(compiled_pass(g, c, "sg-direct"), env_sg.index), nullptr);
  // The indirect gather samples the normals that sg-direct already read as storage: a new
  // kind of read needs its own barrier from the G-buffer write.
  const Barrier* sampled = barrier_on(compiled_pass(g, c, "indirect-gather"), normal.index);
  ASSERT_NE(sampled, nullptr);
  EXPECT_EQ(sampled->src, Access::StorageWrite);
  EXPECT_EQ(sampled->dst, Access::SampledRead);
  // Readback copies hdr out and the host reads it afterwards.
  const Barrier* copy_src = barrier_on(compiled_pass(g, c, "readback"), hdr.index);
  ASSERT_NE(copy_src, nullptr);
  EXPECT_EQ(copy_src->src, Access::StorageWrite);
  EXPECT_EQ(copy_src->dst, Access::TransferRead);
  EXPECT_TRUE(copy_src->memory);
  const Barrier* to_host = final_barrier_on(c, readback.index);
  ASSERT_NE(to_host, nullptr);
  EXPECT_EQ(to_host->src, Access::TransferWrite);
  EXPECT_EQ(to_host->dst, Access::HostRead);
  EXPECT_TRUE(to_host->memory);
  EXPECT_EQ(c.final_barriers.size(), 1u);
  // Every first use of a transient image is a discard.
  for (const CompiledPass& cp : c.order) {
    for (const Barrier& b : cp.barriers) {
      if (b.kind == ResourceKind::Image && c.lifetimes[b.resource].first ==
                                               position(g, c, g.passes()[cp.pass].name)) {
        EXPECT_TRUE(b.discard) << g.resources()[b.resource].name;
      }
    }
  }
}

}  // namespace
}  // namespace sgb::graph
