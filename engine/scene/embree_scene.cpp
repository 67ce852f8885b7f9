#include "scene/embree_scene.h"

#include <embree3/rtcore.h>
#include <fmt/format.h>
#include <pmmintrin.h>
#include <xmmintrin.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <cstring>
#include <thread>
#include <vector>

#include "core/error.h"

namespace sgb {

struct EmbreeScene::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
};

void set_embree_thread_flags() {
  _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
  _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
}

EmbreeScene::EmbreeScene(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles)
    : impl_(std::make_unique<Impl>()) {
  set_embree_thread_flags();
  impl_->device = rtcNewDevice(nullptr);
  if (!impl_->device) throw Error(fmt::format("Embree: rtcNewDevice failed (error {})", int(rtcGetDeviceError(nullptr))));
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  if (!triangles.empty()) {
    RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v = static_cast<float*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), positions.size()));
    auto* t = static_cast<uint32_t*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), triangles.size()));
    if (!v || !t) throw Error("Embree: rtcSetNewGeometryBuffer failed");
    std::memcpy(v, positions.data(), positions.size_bytes());
    std::memcpy(t, triangles.data(), triangles.size_bytes());
    rtcCommitGeometry(geom);
    rtcAttachGeometry(impl_->scene, geom);
    rtcReleaseGeometry(geom);
  }
  rtcCommitScene(impl_->scene);
  if (RTCError e = rtcGetDeviceError(impl_->device); e != RTC_ERROR_NONE)
    throw Error(fmt::format("Embree: scene build failed (error {})", int(e)));
}

EmbreeScene::~EmbreeScene() {
  if (impl_->scene) rtcReleaseScene(impl_->scene);
  if (impl_->device) rtcReleaseDevice(impl_->device);
}

namespace {
// Embree's closed segment [tnear, tfar] for the open interval (t_min, t_max): the next floats
// inwards. With t_min = 0 that is the smallest normal float, not a denormal, which the
// denormals-are-zero mode would read as 0 again. The paper scene's bake shows why it matters: seven
// floor vertices lie exactly in the plane of the red box's front face, and Embree's inclusive tnear
// reported every ray that leaves that plane as a hit at t = 0 (46,259 of its 644 M rays).
glm::vec2 embree_segment(float t_min, float t_max) {
  constexpr float inf = std::numeric_limits<float>::infinity();
  const float lo = t_min == 0.0f ? std::numeric_limits<float>::min() : std::nextafter(t_min, inf);
  return glm::vec2(lo, std::nextafter(t_max, -inf));
}

void fill_ray(RTCRay& r, const gpu::Ray& ray) {
  const glm::vec2 segment = embree_segment(ray.origin_tmin.w, ray.direction_tmax.w);
  r.org_x = ray.origin_tmin.x, r.org_y = ray.origin_tmin.y, r.org_z = ray.origin_tmin.z;
  r.tnear = segment.x;
  r.dir_x = ray.direction_tmax.x, r.dir_y = ray.direction_tmax.y, r.dir_z = ray.direction_tmax.z;
  r.tfar = segment.y;
  r.time = 0.0f;
  r.mask = 0xFFFFFFFFu;
  r.id = 0;
  r.flags = 0;
}

template <class F>
double parallel_for(size_t count, uint32_t threads, F&& body) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> pool;
  const size_t chunk = 4096;
  std::atomic<size_t> next{0};
  for (uint32_t i = 0; i < threads; ++i)
    pool.emplace_back([&] {
      set_embree_thread_flags();
      for (size_t begin; (begin = next.fetch_add(chunk)) < count;)
        for (size_t j = begin; j < std::min(count, begin + chunk); ++j) body(j);
    });
  for (auto& t : pool) t.join();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}
}  // namespace

gpu::RayHit EmbreeScene::intersect(const gpu::Ray& ray) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh{};
  fill_ray(rh.ray, ray);
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return gpu::RayHit{ray.direction_tmax.w, 0.0f, 0.0f, SGB_BVH_INVALID};
  return gpu::RayHit{rh.ray.tfar, rh.hit.u, rh.hit.v, rh.hit.primID};
}

void EmbreeScene::intersect8(const gpu::Ray* rays, gpu::RayHit* hits, uint32_t count) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(32) int valid[8];
  alignas(32) RTCRayHit8 rh;
  for (uint32_t i = 0; i < 8; ++i) {
    const bool on = i < count;
    valid[i] = on ? -1 : 0;
    const gpu::Ray& r = rays[on ? i : 0];
    rh.ray.org_x[i] = r.origin_tmin.x, rh.ray.org_y[i] = r.origin_tmin.y, rh.ray.org_z[i] = r.origin_tmin.z;
    const glm::vec2 segment = embree_segment(r.origin_tmin.w, r.direction_tmax.w);
    rh.ray.tnear[i] = segment.x;
    rh.ray.dir_x[i] = r.direction_tmax.x, rh.ray.dir_y[i] = r.direction_tmax.y, rh.ray.dir_z[i] = r.direction_tmax.z;
    rh.ray.tfar[i] = segment.y;
    rh.ray.time[i] = 0.0f;
    rh.ray.mask[i] = 0xFFFFFFFFu;
    rh.ray.id[i] = i;
    rh.ray.flags[i] = 0;
    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID[i] = RTC_INVALID_GEOMETRY_ID;
  }
  rtcIntersect8(valid, impl_->scene, &context, &rh);
  for (uint32_t i = 0; i < count; ++i) {
    if (rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) hits[i] = gpu::RayHit{rays[i].direction_tmax.w, 0.0f, 0.0f, SGB_BVH_INVALID};
    else hits[i] = gpu::RayHit{rh.ray.tfar[i], rh.hit.u[i], rh.hit.v[i], rh.hit.primID[i]};
  }
}

bool EmbreeScene::occluded(const gpu::Ray& ray) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay r{};
  fill_ray(r, ray);
  rtcOccluded1(impl_->scene, &context, &r);
  return r.tfar < 0.0f;  // Embree sets tfar to -inf when occluded
}

double EmbreeScene::intersect(std::span<const gpu::Ray> rays, std::span<gpu::RayHit> hits, uint32_t threads) const {
  return parallel_for(rays.size(), threads, [&](size_t i) { hits[i] = intersect(rays[i]); });
}

double EmbreeScene::occluded(std::span<const gpu::Ray> rays, std::span<uint8_t> out, uint32_t threads) const {
  return parallel_for(rays.size(), threads, [&](size_t i) { out[i] = occluded(rays[i]) ? 1 : 0; });
}

}  // namespace sgb
