#include "embree/bvh.h"

#include <embree3/rtcore.h>

#include <stdexcept>

namespace snell {
namespace {

RTCGeometry new_shared_geometry(RTCDevice device, RTCGeometryType type, RTCFormat vertex_format, size_t vertex_stride,
                                std::span<const float> vertices, RTCFormat index_format, size_t index_stride,
                                std::span<const uint32_t> indices) {
  RTCGeometry g = rtcNewGeometry(device, type);
  const size_t vertex_count = vertices.size() * sizeof(float) / vertex_stride;
  rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, vertex_format, vertices.data(), 0, vertex_stride,
                             vertex_count);
  if (!indices.empty())
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, index_format, indices.data(), 0, index_stride,
                               indices.size() * sizeof(uint32_t) / index_stride);
  rtcCommitGeometry(g);
  return g;
}

}  // namespace

Bvh::Bvh(Device& device, const GeometryArrays& a) {
  std::lock_guard lock(device.build_mutex());
  const int64_t before = device.bytes_in_use();
  auto dev = static_cast<RTCDevice>(device.handle());
  RTCScene scene = rtcNewScene(dev);
  // Watertight traversal: rays through shared edges never slip between triangles.
  rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);

  auto attach = [&](RTCGeometry g, GeometryType type) {
    const unsigned id = rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);  // the scene owns it now
    geom_type_[id] = uint32_t(type);
    ++geometries_;
  };
  if (!a.triangle_indices.empty())
    attach(new_shared_geometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                               a.triangle_vertices, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), a.triangle_indices),
           GeometryType::Triangles);
  if (!a.quad_indices.empty())
    attach(new_shared_geometry(dev, RTC_GEOMETRY_TYPE_QUAD, RTC_FORMAT_FLOAT3, 3 * sizeof(float), a.quad_vertices,
                               RTC_FORMAT_UINT4, 4 * sizeof(uint32_t), a.quad_indices),
           GeometryType::Quads);
  if (!a.spheres.empty())
    attach(new_shared_geometry(dev, RTC_GEOMETRY_TYPE_SPHERE_POINT, RTC_FORMAT_FLOAT4, 4 * sizeof(float), a.spheres,
                               RTC_FORMAT_UINT, 0, {}),
           GeometryType::Spheres);
  rtcCommitScene(scene);
  if (rtcGetDeviceError(dev) != RTC_ERROR_NONE) {
    rtcReleaseScene(scene);
    throw std::runtime_error("Embree could not build the scene");
  }
  scene_ = scene;
  bytes_ = device.bytes_in_use() - before;
}

Bvh::~Bvh() {
  if (scene_) rtcReleaseScene(static_cast<RTCScene>(scene_));
}

bool Bvh::intersect(Vec3 o, Vec3 d, float t_far, RayHit* hit) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  rh.ray.org_x = o.x;
  rh.ray.org_y = o.y;
  rh.ray.org_z = o.z;
  rh.ray.dir_x = d.x;
  rh.ray.dir_y = d.y;
  rh.ray.dir_z = d.z;
  rh.ray.tnear = 0.0f;  // origins are already offset off the surface by its error bound
  rh.ray.tfar = t_far;
  rh.ray.time = 0;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(static_cast<RTCScene>(scene_), &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
  hit->t = rh.ray.tfar;
  hit->u = rh.hit.u;
  hit->v = rh.hit.v;
  hit->type = GeometryType(geom_type_[rh.hit.geomID]);
  hit->prim = rh.hit.primID;
  hit->ng = {rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z};
  return true;
}

bool Bvh::occluded(Vec3 o, Vec3 d, float t_far) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray;
  ray.org_x = o.x;
  ray.org_y = o.y;
  ray.org_z = o.z;
  ray.dir_x = d.x;
  ray.dir_y = d.y;
  ray.dir_z = d.z;
  ray.tnear = 0.0f;
  ray.tfar = t_far;
  ray.time = 0;
  ray.mask = 0xFFFFFFFFu;
  ray.id = 0;
  ray.flags = 0;
  rtcOccluded1(static_cast<RTCScene>(scene_), &context, &ray);
  return ray.tfar < 0;  // Embree sets tfar to -inf on a hit
}

}  // namespace snell
