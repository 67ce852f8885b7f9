#include "reference/path_tracer.h"

#include <embree3/rtcore.h>
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <numbers>
#include <optional>
#include <thread>

#include "core/error.h"
#include "reference/brdf.h"
#include "reference/environment_light.h"
#include "reference/rng.h"
#include "scene/embree_scene.h"
#include "scene/ray_sets.h"
#include "scene/scene.h"
#include "core/pixel_samples.h"

namespace sgb::reference {

const char* to_string(Mode mode) {
  switch (mode) {
    case Mode::Direct: return "direct";
    case Mode::Indirect: return "indirect";
    case Mode::Combined: return "combined";
    case Mode::Full: return "full";
  }
  return "?";
}

const char* to_string(LightSampling sampling) {
  switch (sampling) {
    case LightSampling::Mis: return "mis";
    case LightSampling::LightOnly: return "light";
    case LightSampling::BrdfOnly: return "brdf";
  }
  return "?";
}

const char* to_string(PixelFilter filter) {
  switch (filter) {
    case PixelFilter::Box: return "box";
    case PixelFilter::PixelCentre: return "pixel-centre";
  }
  return "?";
}

PixelFilter parse_pixel_filter(const std::string& name) {
  for (PixelFilter f : {PixelFilter::Box, PixelFilter::PixelCentre})
    if (name == to_string(f)) return f;
  throw InputError(fmt::format("pixel filter '{}' is not known; expected box or pixel-centre", name));
}

Mode parse_mode(const std::string& name) {
  for (Mode m : {Mode::Direct, Mode::Indirect, Mode::Combined, Mode::Full})
    if (name == to_string(m)) return m;
  throw InputError(fmt::format("mode '{}' is not known; expected direct, indirect, combined or full", name));
}

LightSampling parse_light_sampling(const std::string& name) {
  for (LightSampling s : {LightSampling::Mis, LightSampling::LightOnly, LightSampling::BrdfOnly})
    if (name == to_string(s)) return s;
  throw InputError(fmt::format("light sampling '{}' is not known; expected mis, light or brdf", name));
}

namespace {

constexpr double kPi = std::numbers::pi;

double luminance(const glm::dvec3& c) { return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z; }
double max_component(const glm::dvec3& c) { return std::max(c.x, std::max(c.y, c.z)); }

// Emissive triangles, sampled by area times luminance of their emission (front faces only: the
// side the counter-clockwise winding faces, as glTF defines it).
struct Emitters {
  std::vector<uint32_t> triangles;
  std::vector<double> cdf;             // triangles.size() + 1, normalised
  std::vector<double> pdf_area;        // per scene triangle: area pdf of a point on it (0: not emissive)
  bool empty() const { return triangles.empty(); }
};

struct Surface {
  glm::dvec3 p{0.0};
  glm::vec3 p_float{0.0f};
  glm::dvec3 ng{0.0};      // geometric normal, facing the incoming ray
  glm::dvec3 ns{0.0};      // shading normal, same side as ng
  bool front = false;      // the incoming ray sees the triangle's front (counter-clockwise) side
  uint32_t triangle = 0;
};

struct ThreadStats {
  uint64_t rays = 0;
  uint64_t invalid = 0;
  char pad[48];  // keep threads' counters on their own cache lines
};

}  // namespace

struct ReferenceTracer::Impl {
  std::optional<EmbreeScene> embree;
  std::vector<glm::vec3> positions;
  std::vector<glm::vec3> normals;
  std::vector<glm::uvec3> triangles;
  std::vector<uint32_t> triangle_materials;
  std::vector<BrdfParams> brdfs;
  std::vector<glm::dvec3> emission;  // per material
  EnvironmentLight environment;
  Emitters emitters;
  Camera camera;

  Impl(const ImageF& env, double rot, double intensity) : environment(env, rot, intensity) {}

  Surface surface(const gpu::Ray& ray, const gpu::RayHit& hit) const {
    Surface s;
    s.triangle = hit.triangle;
    const glm::uvec3 t = triangles[hit.triangle];
    const glm::dvec3 a = positions[t.x], b = positions[t.y], c = positions[t.z];
    const double u = hit.u, v = hit.v, w = 1.0 - u - v;
    // Interpolated, not origin + t d: the point lies on the triangle (as in the G-buffer).
    s.p = w * a + u * b + v * c;
    s.p_float = glm::vec3(s.p);
    glm::dvec3 ng = glm::normalize(glm::cross(b - a, c - a));
    glm::dvec3 ns = w * glm::dvec3(normals[t.x]) + u * glm::dvec3(normals[t.y]) + v * glm::dvec3(normals[t.z]);
    const double ns_len = glm::length(ns);
    ns = ns_len > 0.0 ? ns / ns_len : ng;
    const glm::dvec3 d(ray.direction_tmax);
    s.front = glm::dot(ng, d) < 0.0;
    if (!s.front) {
      ng = -ng;
      ns = -ns;
    }
    s.ng = ng;
    s.ns = ns;
    return s;
  }

  gpu::Ray ray_from(const Surface& s, const glm::dvec3& dir, float t_max) const {
    const glm::vec3 o = raysets::offset_ray_origin(s.p_float, glm::vec3(s.ng));
    return gpu::Ray{glm::vec4(o, 0.0f), glm::vec4(glm::vec3(dir), t_max)};
  }

  glm::dvec3 emitted(const Surface& s) const {
    if (!s.front) return glm::dvec3(0.0);
    return emission[triangle_materials[s.triangle]];
  }

  // Solid-angle pdf of emitter sampling for a point reached from `from` at distance `dist`.
  double emitter_pdf(const Surface& light, double dist, const glm::dvec3& dir) const {
    const double pa = emitters.pdf_area[light.triangle];
    const double cos_l = std::abs(glm::dot(light.ng, dir));
    if (!(pa > 0.0) || !(cos_l > 0.0) || !light.front) return 0.0;
    return pa * dist * dist / cos_l;
  }

  glm::dvec3 sample_path(const ReferenceSettings& st, const gpu::Ray& primary, const gpu::RayHit& primary_hit,
                         Rng& rng, ThreadStats& stats) const;
};

ReferenceTracer::ReferenceTracer(const Scene* scene, const ImageF& environment, double env_rotation_deg,
                                 double env_intensity, const Camera& camera)
    : impl_(std::make_unique<Impl>(environment, env_rotation_deg, env_intensity)) {
  Impl& m = *impl_;
  m.camera = camera;
  if (scene) {
    m.positions = scene->positions;
    m.normals = scene->normals;
    m.triangles = scene->triangles;
    m.triangle_materials = scene->triangle_materials;
    for (const Material& mat : scene->materials) {
      m.brdfs.push_back(BrdfParams{glm::dvec3(mat.base_color), double(mat.metallic), double(mat.roughness),
                                   double(mat.specular)});
      m.emission.push_back(glm::dvec3(mat.emission));
    }
    if (m.triangle_materials.size() != m.triangles.size())
      throw Error(fmt::format("reference tracer: the scene has {} triangles but {} triangle materials",
                              m.triangles.size(), m.triangle_materials.size()));
  }
  m.embree.emplace(m.positions, m.triangles);

  Emitters& e = m.emitters;
  e.pdf_area.assign(m.triangles.size(), 0.0);
  std::vector<double> weights, areas;
  for (uint32_t i = 0; i < m.triangles.size(); ++i) {
    const double power = luminance(m.emission[m.triangle_materials[i]]);
    if (!(power > 0.0)) continue;
    const glm::uvec3 t = m.triangles[i];
    const double area = 0.5 * glm::length(glm::cross(glm::dvec3(m.positions[t.y]) - glm::dvec3(m.positions[t.x]),
                                                     glm::dvec3(m.positions[t.z]) - glm::dvec3(m.positions[t.x])));
    if (!(area > 0.0)) continue;
    e.triangles.push_back(i);
    areas.push_back(area);
    weights.push_back(area * power);
  }
  double total = 0.0;
  for (double w : weights) total += w;
  e.cdf.assign(weights.size() + 1, 0.0);
  for (size_t i = 0; i < weights.size(); ++i) {
    e.cdf[i + 1] = e.cdf[i] + weights[i] / total;
    e.pdf_area[e.triangles[i]] = (weights[i] / total) / areas[i];
  }
  if (!e.cdf.empty()) e.cdf.back() = 1.0;
}

ReferenceTracer::~ReferenceTracer() = default;

uint32_t ReferenceTracer::emissive_triangles() const { return uint32_t(impl_->emitters.triangles.size()); }

glm::dvec3 ReferenceTracer::Impl::sample_path(const ReferenceSettings& st, const gpu::Ray& primary,
                                              const gpu::RayHit& primary_hit, Rng& rng, ThreadStats& stats) const {
  uint32_t min_k = 0, max_k = 1;
  switch (st.mode) {
    case Mode::Direct: max_k = 1; break;
    case Mode::Indirect: min_k = 2, max_k = 2; break;
    case Mode::Combined: max_k = 2; break;
    case Mode::Full: max_k = std::max(1u, st.max_depth); break;
  }
  const bool use_light = st.sampling != LightSampling::BrdfOnly;
  const bool use_brdf = st.sampling != LightSampling::LightOnly;
  const bool env_lit = environment.has_energy();

  glm::dvec3 radiance(0.0);
  if (primary_hit.triangle == SGB_BVH_INVALID) {
    if (min_k == 0 && st.background) radiance = environment.eval(glm::normalize(glm::dvec3(primary.direction_tmax)));
    return radiance;
  }
  Surface x = surface(primary, primary_hit);
  if (min_k == 0) radiance += emitted(x);  // an emitter the camera sees: zero reflections
  glm::dvec3 throughput(1.0);
  glm::dvec3 wo = -glm::normalize(glm::dvec3(primary.direction_tmax));

  for (uint32_t k = 1; k <= max_k; ++k) {
    const BrdfParams& brdf = brdfs[triangle_materials[x.triangle]];
    // A shading normal that turns away from the viewer would make the BRDF zero: shade with the
    // geometric normal there instead (grazing silhouettes of smooth meshes).
    const glm::dvec3 n = glm::dot(x.ns, wo) > 0.0 ? x.ns : x.ng;
    const bool counts = k >= min_k;

    // Next-event estimation: the environment and the emitters, each with one sample.
    if (counts && use_light) {
      if (env_lit) {
        const EnvironmentLight::Sample ls = environment.sample(rng.next(), rng.next(), rng.next());
        if (ls.pdf > 0.0 && glm::dot(ls.wi, x.ng) > 0.0 && max_component(ls.radiance) > 0.0) {
          const glm::dvec3 f = brdf_eval(brdf, n, wo, ls.wi);
          const double cos_i = glm::dot(n, ls.wi);
          if (max_component(f) > 0.0 && cos_i > 0.0) {
            ++stats.rays;
            if (!embree->occluded(ray_from(x, ls.wi, INFINITY))) {
              const double w = use_brdf ? power_heuristic(ls.pdf, brdf_pdf(brdf, n, wo, ls.wi)) : 1.0;
              radiance += throughput * f * ls.radiance * (cos_i * w / ls.pdf);
            }
          }
        }
      }
      if (!emitters.empty()) {
        const double u = rng.next(), u1 = rng.next(), u2 = rng.next();
        const size_t i = std::min<size_t>(
            size_t(std::upper_bound(emitters.cdf.begin(), emitters.cdf.end(), u) - emitters.cdf.begin()) - 1,
            emitters.triangles.size() - 1);
        const uint32_t tri = emitters.triangles[i];
        const glm::uvec3 t = triangles[tri];
        const double r = std::sqrt(u1);
        const double b1 = r * (1.0 - u2), b2 = r * u2;
        const glm::dvec3 a = positions[t.x], b = positions[t.y], c = positions[t.z];
        const glm::dvec3 q = (1.0 - b1 - b2) * a + b1 * b + b2 * c;
        const glm::dvec3 ng_light = glm::normalize(glm::cross(b - a, c - a));  // its front side
        glm::dvec3 to = q - x.p;
        const double dist = glm::length(to);
        if (dist > 0.0) {
          to /= dist;
          const double cos_l = -glm::dot(ng_light, to);
          const double cos_i = glm::dot(n, to);
          if (cos_l > 0.0 && cos_i > 0.0 && glm::dot(to, x.ng) > 0.0) {
            const glm::dvec3 f = brdf_eval(brdf, n, wo, to);
            if (max_component(f) > 0.0) {
              const double pdf = emitters.pdf_area[tri] * dist * dist / cos_l;
              // The shadow ray stops short of the light's own triangle (offset both ends).
              const glm::vec3 o = raysets::offset_ray_origin(x.p_float, glm::vec3(x.ng));
              const glm::vec3 qo = raysets::offset_ray_origin(glm::vec3(q), glm::vec3(ng_light));
              ++stats.rays;
              if (!embree->occluded(gpu::Ray{glm::vec4(o, 0.0f), glm::vec4(qo - o, 1.0f)})) {
                const double w = use_brdf ? power_heuristic(pdf, brdf_pdf(brdf, n, wo, to)) : 1.0;
                radiance += throughput * f * emission[triangle_materials[tri]] * (cos_i * w / pdf);
              }
            }
          }
        }
      }
    }

    const bool continues = k < max_k;
    if (!continues && !(counts && use_brdf)) break;
    const double us = rng.next(), u1 = rng.next(), u2 = rng.next();
    const BrdfSample bs = brdf_sample(brdf, n, wo, us, u1, u2);
    if (!(bs.pdf > 0.0) || !(glm::dot(bs.wi, x.ng) > 0.0)) break;  // below the surface: absorbed
    const glm::dvec3 next_throughput = throughput * bs.weight;
    if (!(max_component(next_throughput) > 0.0)) break;
    const gpu::Ray ray = ray_from(x, bs.wi, INFINITY);
    ++stats.rays;
    if (!continues && emitters.empty()) {
      // Last vertex and only the sky can be hit: an occlusion test is all that is needed.
      if (!embree->occluded(ray)) {
        double env_pdf = 0.0;
        const glm::dvec3 le = environment.eval(bs.wi, env_pdf);
        const double w = use_light && env_lit ? power_heuristic(bs.pdf, env_pdf) : 1.0;
        radiance += next_throughput * le * w;
      }
      break;
    }
    const gpu::RayHit hit = embree->intersect(ray);
    if (hit.triangle == SGB_BVH_INVALID) {
      if (counts && use_brdf) {
        double env_pdf = 0.0;
        const glm::dvec3 le = environment.eval(bs.wi, env_pdf);
        const double w = use_light && env_lit ? power_heuristic(bs.pdf, env_pdf) : 1.0;
        radiance += next_throughput * le * w;
      }
      break;
    }
    const Surface next = surface(ray, hit);
    if (counts && use_brdf && next.front) {
      const glm::dvec3 le = emission[triangle_materials[next.triangle]];
      if (max_component(le) > 0.0) {
        const double w =
            use_light ? power_heuristic(bs.pdf, emitter_pdf(next, glm::distance(x.p, next.p), bs.wi)) : 1.0;
        radiance += next_throughput * le * w;
      }
    }
    if (!continues) break;
    throughput = next_throughput;
    if (st.mode == Mode::Full && k >= 2) {
      // Russian roulette from the third reflection on (unbiased: survivors are reweighted).
      const double q = std::clamp(max_component(throughput), 0.05, 1.0);
      if (rng.next() >= q) break;
      throughput /= q;
    }
    wo = -bs.wi;
    x = next;
  }
  return radiance;
}

ReferenceImage ReferenceTracer::render(const ReferenceSettings& st) const {
  const Impl& m = *impl_;
  if (st.width == 0 || st.height == 0 || st.width > 16384 || st.height > 16384)
    throw InputError(fmt::format("reference: image size {}x{} is out of range; expected 1 to 16384 a side", st.width,
                                 st.height));
  if (st.spp == 0 && !(st.time_budget_s > 0.0))
    throw InputError("reference: neither a sample count nor a time budget is set; give --spp N or --time-budget S");
  if (st.time_budget_s < 0.0 || !std::isfinite(st.time_budget_s))
    throw InputError(fmt::format("reference: time budget {} s must be a finite number >= 0", st.time_budget_s));
  if (st.mode == Mode::Full && st.max_depth == 0)
    throw InputError("reference: full mode needs max depth >= 1 (the number of reflections a path may have)");

  const uint32_t w = st.width, h = st.height;
  const size_t pixels = size_t(w) * h;
  const uint32_t threads = st.threads ? st.threads : std::max(1u, std::thread::hardware_concurrency());
  const gpu::CameraRays basis = camera_ray_basis(m.camera, w, h);

  // Tiles of 8x8 pixels, handed out to the workers in order.
  constexpr uint32_t kTile = 8;
  const uint32_t tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  const uint32_t tile_count = tiles_x * tiles_y;

  std::vector<glm::dvec3> sum(pixels, glm::dvec3(0.0)), sum_sq(pixels, glm::dvec3(0.0));
  std::vector<uint32_t> covered(pixels, 0);
  std::vector<gpu::RayHit> primary_hits;  // pixel-centre rays are the same for every sample
  std::vector<ThreadStats> stats(threads);

  const bool centre = st.filter == PixelFilter::PixelCentre;
  const auto pixel_ray = [&](uint32_t x, uint32_t y, double jx, double jy) {
    glm::vec3 d;
    if (centre) {
      d = camera_direction(basis, x, y, w, h);
    } else {
      const float ndc_x = float((double(x) + jx) / double(w) * 2.0 - 1.0);
      const float ndc_y = float((double(y) + jy) / double(h) * 2.0 - 1.0);
      d = glm::normalize(glm::vec3(basis.forward) + ndc_x * glm::vec3(basis.right) - ndc_y * glm::vec3(basis.up));
    }
    return gpu::Ray{glm::vec4(glm::vec3(basis.eye), 0.0f), glm::vec4(d, INFINITY)};
  };

  const auto run_parallel = [&](auto&& tile_body) {
    std::atomic<uint32_t> next{0};
    std::vector<std::thread> pool;
    for (uint32_t t = 0; t < threads; ++t)
      pool.emplace_back([&, t] {
        set_embree_thread_flags();
        for (uint32_t tile; (tile = next.fetch_add(1)) < tile_count;) tile_body(t, tile);
      });
    for (auto& th : pool) th.join();
  };
  const auto for_tile_pixels = [&](uint32_t tile, auto&& body) {
    const uint32_t x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
    for (uint32_t y = y0; y < std::min(h, y0 + kTile); ++y)
      for (uint32_t x = x0; x < std::min(w, x0 + kTile); ++x) body(x, y);
  };

  // Time spent tracing, without what snapshot and progress callbacks take.
  double traced_s = 0.0;
  const auto now = [] { return std::chrono::steady_clock::now(); };
  const auto seconds_since = [&](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(now() - t).count();
  };

  if (centre) {
    const auto primary_start = now();
    primary_hits.resize(pixels);
    run_parallel([&](uint32_t t, uint32_t tile) {
      for_tile_pixels(tile, [&](uint32_t x, uint32_t y) {
        const size_t p = size_t(y) * w + x;
        primary_hits[p] = m.embree->intersect(pixel_ray(x, y, 0.5, 0.5));
        ++stats[t].rays;
      });
    });
    traced_s += seconds_since(primary_start);
  }

  const auto make_image = [&](uint32_t spp) {
    ReferenceImage out;
    out.radiance = ImageF(w, h, 3);
    out.variance = ImageF(w, h, 3);
    out.coverage = ImageF(w, h, 1);
    out.spp = spp;
    for (size_t p = 0; p < pixels; ++p) {
      const glm::dvec3 mean = sum[p] / double(spp);
      for (int c = 0; c < 3; ++c) {
        out.radiance.texels[3 * p + c] = float(mean[c]);
        const double var = spp > 1 ? std::max(0.0, (sum_sq[p][c] - double(spp) * mean[c] * mean[c]) / double(spp - 1))
                                   : 0.0;
        out.variance.texels[3 * p + c] = float(var / double(spp));
      }
      out.coverage.texels[p] = !centre ? float(double(covered[p]) / double(spp))
                                       : (primary_hits[p].triangle != SGB_BVH_INVALID ? 1.0f : 0.0f);
    }
    out.time_ms = traced_s * 1e3;
    for (const ThreadStats& s : stats) {
      out.rays += s.rays;
      out.invalid_samples += s.invalid;
    }
    return out;
  };

  std::vector<uint32_t> snapshots = st.snapshots;
  std::sort(snapshots.begin(), snapshots.end());
  uint32_t done = 0;
  double spp_time_s = 0.0;  // measured seconds per sample per pixel
  while (st.spp == 0 || done < st.spp) {
    // The next pass at most doubles the samples (1, 1, 2, 4, ...), ends at the next snapshot or
    // the target, and is cut so that it should end inside the time budget.
    uint32_t pass = std::max(1u, done);
    if (st.spp) pass = std::min(pass, st.spp - done);
    for (uint32_t s : snapshots)
      if (s > done) {
        pass = std::min(pass, s - done);
        break;
      }
    if (st.time_budget_s > 0.0 && done > 0) {
      const double left = st.time_budget_s - traced_s;
      if (left < spp_time_s * 0.5) break;
      pass = std::min(pass, std::max(1u, uint32_t(left / std::max(spp_time_s, 1e-9))));
    }
    const auto pass_start = now();
    const uint32_t s0 = done, s1 = done + pass;
    run_parallel([&](uint32_t t, uint32_t tile) {
      ThreadStats& ts = stats[t];
      for_tile_pixels(tile, [&](uint32_t x, uint32_t y) {
        const size_t p = size_t(y) * w + x;
        // At pixel centres every sample starts with the centre ray and its cached hit; the box
        // filter's sample s takes the pixel's scrambled sequence point s.
        const gpu::Ray centre_ray = centre ? pixel_ray(x, y, 0.5, 0.5) : gpu::Ray{};
        const glm::uvec2 scramble = pixel_sample_scramble(st.seed, p);
        for (uint32_t s = s0; s < s1; ++s) {
          Rng rng(st.seed, p, s);
          gpu::Ray ray = centre_ray;
          gpu::RayHit hit;
          if (!centre) {
            const glm::dvec2 j = pixel_sample(s, scramble);
            ray = pixel_ray(x, y, j.x, j.y);
            hit = m.embree->intersect(ray);
            ++ts.rays;
            if (hit.triangle != SGB_BVH_INVALID) ++covered[p];
          } else {
            hit = primary_hits[p];
          }
          glm::dvec3 l = m.sample_path(st, ray, hit, rng, ts);
          if (!std::isfinite(l.x) || !std::isfinite(l.y) || !std::isfinite(l.z)) {
            ++ts.invalid;
            l = glm::dvec3(0.0);
          }
          sum[p] += l;
          sum_sq[p] += l * l;
        }
      });
    });
    done = s1;
    const double pass_s = seconds_since(pass_start);
    traced_s += pass_s;
    spp_time_s = pass_s / double(pass);
    if (st.on_progress) {
      RenderProgress pr;
      pr.spp = done;
      pr.target_spp = st.spp;
      pr.elapsed_s = traced_s;
      if (st.spp) pr.eta_s = spp_time_s * double(st.spp - done);
      if (st.time_budget_s > 0.0) pr.eta_s = std::max(0.0, std::min(pr.eta_s < 0 ? 1e300 : pr.eta_s,
                                                                   st.time_budget_s - pr.elapsed_s));
      st.on_progress(pr);
    }
    if (st.on_snapshot && std::binary_search(snapshots.begin(), snapshots.end(), done)) st.on_snapshot(make_image(done));
  }
  return make_image(done);
}

}  // namespace sgb::reference
