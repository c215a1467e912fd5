#include "integrators/ray_queue.h"

#include <algorithm>

namespace snell {
namespace {

constexpr int kCellBits = 2;  // per axis: 4 x 4 x 4 origin cells
constexpr uint32_t kCells = 1u << kCellBits;
constexpr uint32_t kKeys = 8u << (3 * kCellBits);  // direction octant x origin cell

// The 2 bits of a cell index spread to every third bit (Morton order).
constexpr uint32_t kSpread[4] = {0b000000, 0b000001, 0b001000, 0b001001};

// Branch-free: cells are looked up for every ray of every bounce, and the
// comparisons of a clamp would mispredict. NaN falls into cell 0.
uint32_t cell(float v, float lo, float scale) {
  const float c = std::min(float(kCells - 1), std::max(0.0f, (v - lo) * scale));
  return uint32_t(c);
}

}  // namespace

RayQueue::RayQueue(size_t capacity, Vec3 scene_center, float scene_radius) {
  const float r = scene_radius > 0 ? scene_radius : 1.0f;
  lo_ = scene_center - Vec3{r, r, r};
  cells_per_unit_ = float(kCells) / (2.0f * r);
  // Room for one vector past the capacity: kernels append whole vectors.
  capacity += kLanePadding;
  for (LaneArray<float>* a : {&ox_, &oy_, &oz_, &dx_, &dy_, &dz_, &t_far_, &sx_, &sy_, &sz_, &sdx_, &sdy_, &sdz_, &st_,
                              &st_hit_, &t_hit_})
    a->reset(capacity);
  for (LaneArray<uint32_t>* a : {&owner_, &order_, &sprim_, &prim_}) a->reset(capacity);
  for (LaneArray<uint8_t>* a : {&stype_, &sblocked_, &type_, &blocked_}) a->reset(capacity);
  key_.reset(capacity);
}

size_t RayQueue::bytes() const {
  size_t b = 0;
  for (const LaneArray<float>* a : {&ox_, &oy_, &oz_, &dx_, &dy_, &dz_, &t_far_, &sx_, &sy_, &sz_, &sdx_, &sdy_, &sdz_,
                                    &st_, &st_hit_, &t_hit_})
    b += a->bytes();
  for (const LaneArray<uint32_t>* a : {&owner_, &order_, &sprim_, &prim_}) b += a->bytes();
  for (const LaneArray<uint8_t>* a : {&stype_, &sblocked_, &type_, &blocked_}) b += a->bytes();
  return b + key_.bytes();
}

void RayQueue::sort(const Source& r, size_t n) {
  uint32_t count[kKeys + 1] = {};
  for (size_t i = 0; i < n; ++i) {
    const uint32_t octant = uint32_t(r.dx[i] < 0) | uint32_t(r.dy[i] < 0) << 1 | uint32_t(r.dz[i] < 0) << 2;
    const uint32_t m = kSpread[cell(r.ox[i], lo_.x, cells_per_unit_)] |
                       kSpread[cell(r.oy[i], lo_.y, cells_per_unit_)] << 1 |
                       kSpread[cell(r.oz[i], lo_.z, cells_per_unit_)] << 2;
    const uint32_t key = octant << (3 * kCellBits) | m;
    key_[i] = uint16_t(key);
    ++count[key + 1];
  }
  for (uint32_t k = 0; k < kKeys; ++k) count[k + 1] += count[k];
  // One stable counting pass, then the stream in that order.
  for (size_t i = 0; i < n; ++i) order_[count[key_[i]]++] = uint32_t(i);
  for (size_t j = 0; j < n; ++j) {
    const uint32_t e = order_[j];
    sx_[j] = r.ox[e];
    sy_[j] = r.oy[e];
    sz_[j] = r.oz[e];
    sdx_[j] = r.dx[e];
    sdy_[j] = r.dy[e];
    sdz_[j] = r.dz[e];
    st_[j] = r.t_far ? r.t_far[e] : kInf;
  }
}

RayStream RayQueue::sorted_stream() {
  return {sx_.data(), sy_.data(), sz_.data(), sdx_.data(), sdy_.data(), sdz_.data(), st_.data()};
}

void RayQueue::intersect(const Bvh& bvh, RayLog* log) {
  if (n_ == 0) return;
  sort(entries(), n_);
  const RayStream s = sorted_stream();
  if (log) log->record(RayKind::Closest, s, n_);
  bvh.intersect_stream(s, n_, {sprim_.data(), stype_.data(), st_hit_.data()});
  for (size_t j = 0; j < n_; ++j) {
    const uint32_t e = order_[j];
    prim_[e] = sprim_[j];
    type_[e] = stype_[j];
    t_hit_[e] = st_hit_[j];
  }
}

void RayQueue::occluded(const Bvh& bvh, RayLog* log) {
  if (n_ == 0) return;
  sort(entries(), n_);
  const RayStream s = sorted_stream();
  if (log) log->record(RayKind::Shadow, s, n_);
  bvh.occluded_stream(s, n_, sblocked_.data());
  for (size_t j = 0; j < n_; ++j) blocked_[order_[j]] = sblocked_[j];
}

}  // namespace snell

namespace snell {

void RayQueue::intersect_dense(const Bvh& bvh, RayLog* log, const Vec3Lanes& o, const Vec3Lanes& d, size_t n,
                               uint32_t* prim, uint32_t* type, float* t) {
  if (n == 0) return;
  sort({o.x.data(), o.y.data(), o.z.data(), d.x.data(), d.y.data(), d.z.data(), nullptr}, n);
  const RayStream s = sorted_stream();
  if (log) log->record(RayKind::Closest, s, n);
  bvh.intersect_stream(s, n, {sprim_.data(), stype_.data(), st_hit_.data()});
  for (size_t j = 0; j < n; ++j) {
    const uint32_t lane = order_[j];
    prim[lane] = sprim_[j];
    type[lane] = stype_[j];
    t[lane] = st_hit_[j];
  }
}

}  // namespace snell
