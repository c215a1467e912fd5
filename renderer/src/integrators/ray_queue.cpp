#include "integrators/ray_queue.h"

#include <algorithm>

namespace snell {
namespace {

constexpr int kCellBits = 4;  // per axis: 16 x 16 x 16 origin cells
constexpr uint32_t kCells = 1u << kCellBits;

// Interleave the low 4 bits of x, y and z (Morton order).
uint32_t morton3(uint32_t x, uint32_t y, uint32_t z) {
  uint32_t m = 0;
  for (int b = 0; b < kCellBits; ++b)
    m |= (((x >> b) & 1u) << (3 * b)) | (((y >> b) & 1u) << (3 * b + 1)) | (((z >> b) & 1u) << (3 * b + 2));
  return m;
}

uint32_t cell(float v, float lo, float scale) {
  const float c = (v - lo) * scale;
  // NaN and out-of-box origins fall into the border cells.
  return c >= float(kCells - 1) ? kCells - 1 : (c > 0 ? uint32_t(c) : 0u);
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
  for (LaneArray<uint32_t>* a : {&owner_, &order_, &order_tmp_, &sprim_, &prim_}) a->reset(capacity);
  for (LaneArray<uint8_t>* a : {&stype_, &sblocked_, &type_, &blocked_}) a->reset(capacity);
  key_.reset(capacity);
  key_tmp_.reset(capacity);
}

size_t RayQueue::bytes() const {
  size_t b = 0;
  for (const LaneArray<float>* a : {&ox_, &oy_, &oz_, &dx_, &dy_, &dz_, &t_far_, &sx_, &sy_, &sz_, &sdx_, &sdy_, &sdz_,
                                    &st_, &st_hit_, &t_hit_})
    b += a->bytes();
  for (const LaneArray<uint32_t>* a : {&owner_, &order_, &order_tmp_, &sprim_, &prim_}) b += a->bytes();
  for (const LaneArray<uint8_t>* a : {&stype_, &sblocked_, &type_, &blocked_}) b += a->bytes();
  return b + key_.bytes() + key_tmp_.bytes();
}

void RayQueue::sort() {
  for (size_t i = 0; i < n_; ++i) {
    const uint32_t octant = (dx_[i] < 0 ? 1u : 0u) | (dy_[i] < 0 ? 2u : 0u) | (dz_[i] < 0 ? 4u : 0u);
    const uint32_t m = morton3(cell(ox_[i], lo_.x, cells_per_unit_), cell(oy_[i], lo_.y, cells_per_unit_),
                               cell(oz_[i], lo_.z, cells_per_unit_));
    key_[i] = uint16_t((octant << (3 * kCellBits)) | m);
    order_[i] = uint32_t(i);
  }
  // Two stable counting passes over 8-bit digits.
  uint16_t* keys = key_.data();
  uint16_t* keys_out = key_tmp_.data();
  uint32_t* order = order_.data();
  uint32_t* order_out = order_tmp_.data();
  for (int shift = 0; shift < 16; shift += 8) {
    uint32_t count[257] = {};
    for (size_t i = 0; i < n_; ++i) ++count[((keys[i] >> shift) & 0xFF) + 1];
    for (int d = 0; d < 256; ++d) count[d + 1] += count[d];
    for (size_t i = 0; i < n_; ++i) {
      const uint32_t at = count[(keys[i] >> shift) & 0xFF]++;
      keys_out[at] = keys[i];
      order_out[at] = order[i];
    }
    std::swap(keys, keys_out);
    std::swap(order, order_out);
  }
  // After two passes the sorted order is back in order_.
  for (size_t j = 0; j < n_; ++j) {
    const uint32_t e = order_[j];
    sx_[j] = ox_[e];
    sy_[j] = oy_[e];
    sz_[j] = oz_[e];
    sdx_[j] = dx_[e];
    sdy_[j] = dy_[e];
    sdz_[j] = dz_[e];
    st_[j] = t_far_[e];
  }
}

RayStream RayQueue::sorted_stream() {
  return {sx_.data(), sy_.data(), sz_.data(), sdx_.data(), sdy_.data(), sdz_.data(), st_.data()};
}

void RayQueue::intersect(const Bvh& bvh, RayLog* log) {
  if (n_ == 0) return;
  sort();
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
  sort();
  const RayStream s = sorted_stream();
  if (log) log->record(RayKind::Shadow, s, n_);
  bvh.occluded_stream(s, n_, sblocked_.data());
  for (size_t j = 0; j < n_; ++j) blocked_[order_[j]] = sblocked_[j];
}

}  // namespace snell
