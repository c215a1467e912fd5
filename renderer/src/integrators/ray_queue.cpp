#include "integrators/ray_queue.h"

#include <algorithm>
#include <chrono>

namespace snell {
namespace {

// Keys: the direction octant and one of 4 x 4 x 4 origin cells along a Morton
// curve (kernel_ray_keys computes them).
constexpr uint32_t kCells = 4;
constexpr uint32_t kKeys = 8 * kCells * kCells * kCells;

}  // namespace

constexpr uint32_t kCalibration = 8, kProbeEvery = 64;
constexpr double kAverageWeight = 0.25;  // running averages weight the last calls most

bool TraversalChoice::measuring() const { return calls_ < kCalibration || calls_ % kProbeEvery == 0; }

void TraversalChoice::record(const double seconds[2], const size_t rays[2]) {
  for (int m = 0; m < 2; ++m) {
    if (rays[m] == 0) continue;
    const double cost = seconds[m] / double(rays[m]);
    cost_[m] = cost_[m] == 0 ? cost : cost_[m] + kAverageWeight * (cost - cost_[m]);
  }
  ++calls_;
}

// Trace a stream's packets with `trace(first, count, coherent)`: all one way,
// or alternately both ways, timed, when the choice is being measured.
template <typename Trace>
void trace_packets(TraversalChoice& choice, size_t n, size_t packet, Trace&& trace) {
  if (!choice.measuring() || n < 4 * packet) {
    trace(0, n, choice.coherent());
    choice.skip();
    return;
  }
  double seconds[2] = {0, 0};
  size_t rays[2] = {0, 0};
  for (size_t i = 0, k = 0; i < n; i += packet, ++k) {
    const int m = int(k % 2);
    const size_t count = std::min(packet, n - i);
    const auto start = std::chrono::steady_clock::now();
    trace(i, count, m == 1);
    seconds[m] += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    rays[m] += count;
  }
  choice.record(seconds, rays);
}

RayQueue::RayQueue(size_t capacity, Vec3 scene_center, float scene_radius) {
  const float r = scene_radius > 0 ? scene_radius : 1.0f;
  lo_ = scene_center - Vec3{r, r, r};
  cells_per_unit_ = float(kCells) / (2.0f * r);
  // Room for one vector past the capacity: kernels append whole vectors.
  capacity_ = capacity + kLanePadding;
  for (LaneArray<float>* a : {&ox_, &oy_, &oz_, &dx_, &dy_, &dz_, &t_far_}) a->reset(capacity_);
  for (LaneArray<uint32_t>* a : {&owner_, &order_, &key_}) a->reset(capacity_);
  blocked_.reset(capacity_);
}

size_t RayQueue::bytes() const {
  size_t b = 0;
  for (const LaneArray<float>* a : {&ox_, &oy_, &oz_, &dx_, &dy_, &dz_, &t_far_, &sx_, &sy_, &sz_, &sdx_, &sdy_, &sdz_,
                                    &st_})
    b += a->bytes();
  for (const LaneArray<uint32_t>* a : {&owner_, &order_, &key_}) b += a->bytes();
  return b + blocked_.bytes();
}

void RayQueue::sort(const RayStream& r, size_t n) {
  const RayArrays rays{r.ox, r.oy, r.oz, r.dx, r.dy, r.dz, r.t_far};
  kernel_ray_keys(rays, n, lo_, cells_per_unit_, key_.data());
  // One stable counting pass.
  uint32_t count[kKeys + 1] = {};
  for (size_t i = 0; i < n; ++i) ++count[key_[i] + 1];
  for (uint32_t k = 0; k < kKeys; ++k) count[k + 1] += count[k];
  for (size_t i = 0; i < n; ++i) order_[count[key_[i]]++] = uint32_t(i);
}

// The log sees the stream Embree traces, in its order, as one sorted stream.
void RayQueue::log_sorted(RayLog* log, RayKind kind, const RayStream& r, size_t n) {
  if (!log) return;
  if (sx_.size() == 0)
    for (LaneArray<float>* a : {&sx_, &sy_, &sz_, &sdx_, &sdy_, &sdz_, &st_}) a->reset(capacity_);
  float* const out[7] = {sx_.data(), sy_.data(), sz_.data(), sdx_.data(), sdy_.data(), sdz_.data(), st_.data()};
  kernel_gather_rays({r.ox, r.oy, r.oz, r.dx, r.dy, r.dz, r.t_far}, order_.data(), n, out);
  log->record(kind, {sx_.data(), sy_.data(), sz_.data(), sdx_.data(), sdy_.data(), sdz_.data(), st_.data()}, n);
}

void RayQueue::occluded(const Bvh& bvh, RayLog* log) {
  if (n_ == 0) return;
  const RayStream rays = entries();
  sort(rays, n_);
  log_sorted(log, RayKind::Shadow, rays, n_);
  trace_packets(traversal_, n_, size_t(bvh.packet_width()), [&](size_t i, size_t count, bool coherent) {
    bvh.occluded_gathered(rays, order_.data() + i, count, blocked_.data(), coherent);
  });
}

void RayQueue::intersect_dense(const Bvh& bvh, RayLog* log, const Vec3Lanes& o, const Vec3Lanes& d, size_t n,
                               uint32_t* prim, uint32_t* type, float* t) {
  if (n == 0) return;
  const RayStream rays{o.x.data(), o.y.data(), o.z.data(), d.x.data(), d.y.data(), d.z.data(), nullptr};
  sort(rays, n);
  log_sorted(log, RayKind::Closest, rays, n);
  trace_packets(traversal_, n, size_t(bvh.packet_width()), [&](size_t i, size_t count, bool coherent) {
    bvh.intersect_gathered(rays, order_.data() + i, count, {prim, type, t}, coherent);
  });
}

}  // namespace snell
