#include "integrators/path_batch.h"

#include <algorithm>
#include <bit>
#include <vector>

#include "core/sampling.h"
#include "integrators/split.h"

namespace snell {

// Finished samples wait for older ones of the batch before they reach the film;
// rings four times the batch's size let lanes run ahead of a long path.
constexpr uint32_t kRingSlack = 2;

struct PathBatch::Rings {
  struct Record {
    int32_t x = 0, y = 0;
    uint32_t first_slot = 0;  // ring index of the sample's slot 0
    uint32_t open = 0;        // first-bounce rays of the sample still in flight
    uint32_t replica = 0;     // the sample's replica (snell/tile_buffer.h)
  };
  std::vector<Record> records;
  std::vector<Rgb> slots;
  uint64_t head = 0, tail = 0;            // records admitted and retired (counters; index = counter & mask)
  uint64_t slot_head = 0, slot_tail = 0;  // likewise for slots
  uint32_t record_mask = 0, slot_mask = 0;

  Rings(uint32_t lanes, uint32_t split) {
    const uint32_t s = std::bit_ceil(kRingSlack * lanes);
    slots.resize(s);
    slot_mask = s - 1;
    const uint32_t r = std::bit_ceil(kRingSlack * lanes / split + 1);
    records.resize(r);
    record_mask = r - 1;
  }
  Record& record(uint32_t index) { return records[index]; }
  Rgb& slot(uint32_t first_slot, uint32_t k) { return slots[(first_slot + k) & slot_mask]; }
  Rgb& slot(const Record& r, uint32_t k) { return slot(r.first_slot, k); }
  bool has_room(uint32_t split) const {
    return tail - head < records.size() && slot_tail - slot_head + split <= slots.size();
  }
  size_t bytes() const { return records.size() * sizeof(Record) + slots.size() * sizeof(Rgb); }
};

PathBatch::PathBatch(const Scene& scene, const KernelScene& kernel_scene, const PathSettings& settings,
                     const BatchOptions& options)
    : scene_(scene),
      kscene_(kernel_scene),
      settings_(settings),
      log_(options.log),
      capacity_(uint32_t(padded_lanes(std::max(options.lanes, settings.split)))),
      closest_(capacity_, scene.center(), scene.radius()),
      shadow_(capacity_, scene.center(), scene.radius()),
      rings_(std::make_unique<Rings>(capacity_, settings.split)) {
  // One lane more than the batch: lane capacity_ is the scratch lane that
  // the kernels' padding entries write to.
  lanes_.reset(capacity_ + 1);
  for (LaneArray<uint32_t>* a : {&scalar_list_, &diffuse_list_, &specular_list_, &glossy_list_, &scalar_shade_list_})
    a->reset(capacity_ + kLanePadding);
}

PathBatch::~PathBatch() = default;

size_t PathBatch::bytes() const {
  size_t lists = 0;
  for (const LaneArray<uint32_t>* a : {&scalar_list_, &diffuse_list_, &specular_list_, &glossy_list_, &scalar_shade_list_})
    lists += a->bytes();
  return lanes_.bytes() + closest_.bytes() + shadow_.bytes() + rings_->bytes() + lists;
}

void PathBatch::run(const BatchWork& work, TileBuffer& out, const std::atomic<bool>* cancel, Counters& counters) {
  counters_ = &counters;
  seed_ = work.seed;
  cursor_x_ = work.rect.x;
  cursor_y_ = work.rect.y;
  cursor_i_ = work.first;
  cursor_done_ = work.rect.width <= 0 || work.rect.height <= 0 || work.count == 0;
  pixel_key_valid_ = false;
  active_ = reserved_ = 0;
  Rings& r = *rings_;
  r.head = r.tail = r.slot_head = r.slot_tail = 0;
  for (;;) {
    if (cancel && cancel->load(std::memory_order_relaxed)) return;
    admit(work);
    if (active_ == 0) break;
    trace_closest();
    resolve_hits();
    shade();
    trace_shadows();
    compact();
    retire(out);
  }
  retire(out);
}

// --- 1. Admission ----------------------------------------------------------------

// New camera samples take free lanes while the lanes' first-bounce rays stay
// within the batch: a sample stands for `split` of them from the start, so its
// split at the first bounce always finds lanes free.
bool PathBatch::admit(const BatchWork& work) {
  Rings& r = *rings_;
  const uint32_t split = settings_.split;
  const Camera& camera = scene_.camera();
  const uint32_t first_new = active_;
  while (!cursor_done_ && reserved_ + split <= capacity_ && r.has_room(split)) {
    const uint32_t rec_index = uint32_t(r.tail++ & r.record_mask);
    Rings::Record& rec = r.record(rec_index);
    rec = {cursor_x_, cursor_y_, uint32_t(r.slot_tail & r.slot_mask), split, replica_of(cursor_i_)};
    for (uint32_t k = 0; k < split; ++k) r.slot(rec, k) = Rgb{};
    r.slot_tail += split;

    const uint32_t lane = active_++;
    reserved_ += split;
    PathLanes& l = lanes_;
    // The sampler's key is the pixel's replica's (core/sampler.h camera_sampler):
    // the pixel's part hashed once per pixel, not per sample.
    if (!pixel_key_valid_) {
      const uint64_t pixel = uint64_t(cursor_y_) * uint64_t(camera.width()) + uint64_t(cursor_x_);
      pixel_key_ = Sampler(seed_, Stream::Camera, pixel, 0).scramble_key();
      pixel_key_valid_ = true;
    }
    l.key[lane] = replica_key(pixel_key_, replica_of(cursor_i_));
    l.index[lane] = cursor_i_ / kReplicas;
    l.dim[lane] = 0;
    l.record[lane] = rec_index;
    l.first_slot[lane] = rec.first_slot;
    l.slot[lane] = 0;
    l.slots[lane] = split;
    l.chain[lane] = 1;
    l.depth[lane] = 1;
    l.px[lane] = cursor_x_;
    l.py[lane] = cursor_y_;
    l.beta.set(lane, Rgb(1));
    l.rr.set(lane, Rgb(1));
    l.acc.set(lane, Rgb{});
    ++counters_->camera_paths;

    // Next pixel sample: samples of a pixel in order, pixels row by row.
    if (++cursor_i_ == work.first + work.count) {
      cursor_i_ = work.first;
      pixel_key_valid_ = false;
      if (++cursor_x_ == work.rect.x + work.rect.width) {
        cursor_x_ = work.rect.x;
        if (++cursor_y_ == work.rect.y + work.rect.height) cursor_done_ = true;
      }
    }
  }
  // Camera rays through the jittered pixel positions.
  kernel_camera_rays(camera, lanes_, first_new, active_ - first_new);
  return active_ > first_new;
}

// --- 2. Closest hits -------------------------------------------------------------

void PathBatch::trace_closest() {
  closest_.intersect_dense(scene_.bvh(), log_, lanes_.o, lanes_.d, active_, lanes_.prim.data(), lanes_.type.data(),
                           lanes_.t_hit.data());
  counters_->rays += active_;
}

// --- 3. Hits ---------------------------------------------------------------------

// The kernel reconstructs every hit, adds emission and plays Russian roulette
// past the first bounce and gives each lane its role; the scalar code then
// takes the environment and the camera segment's surfaces.
void PathBatch::resolve_hits() {
  PathLanes& l = lanes_;
  lists_ = {};
  lists_.scalar = scalar_list_.data();
  lists_.diffuse = diffuse_list_.data();
  lists_.specular = specular_list_.data();
  lists_.glossy = glossy_list_.data();
  lists_.scalar_shade = scalar_shade_list_.data();
  kernel_hits(kscene_, settings_, l, active_, lists_);
  const LightSet& lights = scene_.lights();
  const Rgb* env = lights.environment();
  for (uint32_t e = 0; e < lists_.scalar_count; ++e) {
    const uint32_t lane = scalar_list_[e];
    if (l.role[lane] == kRoleChain) {
      chain_hit(lane);
      continue;
    }
    // The environment, seen through specular surfaces in full, after a
    // BSDF sample weighted against light sampling.
    if (env && !env->is_black()) {
      float w = 1.0f;
      if (!l.chain[lane] && !l.delta[lane])
        w = power_heuristic(l.bsdf_pdf[lane], lights.pdf_environment(l.d.get(lane), l.side.get(lane)));
      l.acc.set(lane, l.acc.get(lane) + l.beta.get(lane) * *env * w);
    }
    l.role[lane] = kRoleEnded;
  }
}

// The camera segment: emission counts in full; a specular surface splits the
// budget between its branches, the first diffuse or glossy one splits the path.
void PathBatch::chain_hit(uint32_t lane) {
  PathLanes& l = lanes_;
  const SurfaceHit hit = l.hit(lane);
  const Vec3 wo = -l.d.get(lane);
  l.acc.set(lane, l.acc.get(lane) + l.beta.get(lane) * scene_.emitted(hit, wo));
  if (l.depth[lane] >= settings_.max_depth) {
    l.role[lane] = kRoleEnded;
    return;
  }
  if (scene_.material_of(hit).is_specular()) specular_branches(lane);
  else expand_at_first_bounce(lane);
}

// The role and the list a lane shading at its current hit takes.
void PathBatch::queue_for_shading(uint32_t lane) {
  const auto kind = MaterialKind(kscene_.kind[lanes_.shape[lane]]);
  if (kind == MaterialKind::Diffuse && kscene_.single_quad_light) {
    lanes_.role[lane] = kRoleDiffuse;
    diffuse_list_[lists_.diffuse_count++] = lane;
  } else if (kind == MaterialKind::Conductor || kind == MaterialKind::Dielectric) {
    lanes_.role[lane] = kRoleSpecular;
    specular_list_[lists_.specular_count++] = lane;
  } else if (kind == MaterialKind::RoughConductor && kscene_.single_quad_light) {
    lanes_.role[lane] = kRoleGlossy;
    glossy_list_[lists_.glossy_count++] = lane;
  } else {
    lanes_.role[lane] = kRoleScalarShade;
    scalar_shade_list_[lists_.scalar_shade_count++] = lane;
  }
}

// `slots` independent continuations, each with its own light sample; their
// sample indices are the sample's slots, so the split rays of one pixel sample
// are stratified together. They sum to the sample's value, so each carries
// 1 / slots of the throughput. The first stays in this lane and keeps adding
// to its radiance (the hit kernel does the same when there is one slot).
void PathBatch::expand_at_first_bounce(uint32_t lane) {
  PathLanes& l = lanes_;
  const uint32_t budget = l.slots[lane];
  const Sampler s = l.sampler(lane);
  const uint64_t first_index = s.index() * settings_.split + l.slot[lane];
  const Rgb beta = l.beta.get(lane) * (1.0f / float(budget));
  l.chain[lane] = 0;
  l.slots[lane] = 1;
  for (uint32_t k = 0; k < budget; ++k) {
    uint32_t j = lane;
    if (k > 0) {
      j = active_++;
      l.split_off(j, lane);
    }
    l.slot[j] = l.slot[lane] + k;
    l.set_sampler(j, s.at_index(first_index + k));
    l.beta.set(j, beta);
    queue_for_shading(j);
  }
}

// A specular surface before the first diffuse or glossy bounce: every branch
// is followed, with the lane's budget divided between them (split.h).
void PathBatch::specular_branches(uint32_t lane) {
  PathLanes& l = lanes_;
  const SurfaceHit hit = l.hit(lane);
  const Vec3 wo_world = -l.d.get(lane);
  const ShadingPoint sp = shading_point(hit, wo_world);
  SpecularBranch branches[2];
  const int n = scene_.material_of(hit).specular_branches(sp.wo, branches);
  if (n == 0) {
    l.role[lane] = kRoleEnded;
    return;
  }
  const float shares[2] = {branches[0].fresnel_share, n == 2 ? branches[1].fresnel_share : 0.0f};
  BranchBudget budgets[2];
  Sampler s = l.sampler(lane);
  divide_split_budget(l.slots[lane], shares, n, s.next_1d(), budgets);
  l.set_sampler(lane, s);
  deposit(lane);
  const Rgb beta = l.beta.get(lane), rr = l.rr.get(lane);
  const uint32_t record = l.record[lane], depth = l.depth[lane];
  uint32_t branch_slot = l.slot[lane];
  bool lane_used = false;
  for (int b = 0; b < n; ++b) {
    const uint32_t rays = budgets[b].rays;
    if (rays == 0) continue;
    const SpecularBranch& br = branches[b];
    const Vec3 wi = sp.frame.to_world(br.wi);
    if (!geometric_side_ok(hit, wo_world, wi, br.lobe & kTransmission)) {
      finish_slots(record, rays);  // the branch's rays end here, dark
      branch_slot += rays;
      continue;
    }
    const uint32_t j = lane_used ? new_lane_like(lane) : lane;
    lane_used = true;
    const float eta = settings_.eta_scaling ? br.eta_ratio * br.eta_ratio : 1.0f;
    l.beta.set(j, beta * br.weight * (budgets[b].weight_scale * eta));
    l.rr.set(j, rr * br.weight * budgets[b].weight_scale);
    l.depth[j] = depth + 1;
    l.slot[j] = branch_slot;
    l.slots[j] = rays;
    l.role[j] = kRoleContinue;
    const Ray next = spawn_ray(hit, wi);
    l.o.set(j, next.o);
    l.d.set(j, next.d);
    branch_slot += rays;
  }
  if (!lane_used) {
    l.slots[lane] = 0;  // every branch's rays were finished above
    l.role[lane] = kRoleEnded;
  }
}

// --- 4. Shading ------------------------------------------------------------------

// Grouped by material kind: diffuse and rough conductor vertices (in a scene
// the kernels can light) and smooth specular ones go to the vector kernels,
// the rest to the scalar code, lane by lane.
void PathBatch::shade() {
  shadow_.clear();
  ShadowSink sink = shadow_.sink();
  shade_nonspecular(kRoleDiffuse, diffuse_list_.data(), lists_.diffuse_count, sink);
  shade_nonspecular(kRoleGlossy, glossy_list_.data(), lists_.glossy_count, sink);
  shadow_.set_size(sink.count);
  pad_list(specular_list_.data(), lists_.specular_count);
  kernel_shade_specular(kscene_, settings_, lanes_, specular_list_.data(), lists_.specular_count);
  for (uint32_t e = 0; e < lists_.scalar_shade_count; ++e) shade_scalar(scalar_shade_list_[e]);
}

// Dense when at least half the lanes take the role (path_kernels.h): on the
// example scenes, diffuse vertices in the Cornell box and both pools.
void PathBatch::shade_nonspecular(LaneRole role, uint32_t* list, uint32_t count, ShadowSink& sink) {
  if (count == 0) return;
  if (2 * count >= active_) {
    kernel_shade_nonspecular(kscene_, settings_, lanes_, role, nullptr, 0, active_, sink);
  } else {
    pad_list(list, count);
    kernel_shade_nonspecular(kscene_, settings_, lanes_, role, list, count, 0, sink);
  }
}

// A vertex the kernels do not cover (several lights, or other light shapes,
// or a rough conductor): the scalar definition of the step.
void PathBatch::shade_scalar(uint32_t lane) {
  PathLanes& l = lanes_;
  const SurfaceHit hit = l.hit(lane);
  const Vec3 wo_world = -l.d.get(lane);
  const Material& material = scene_.material_of(hit);
  const ShadingPoint sp = shading_point(hit, wo_world);
  Sampler sampler = l.sampler(lane);
  const uint32_t depth = l.depth[lane];

  // Light the vertex directly, unless the path is already as long as allowed.
  if (!material.is_specular() && depth < settings_.max_depth) {
    Ray shadow;
    Rgb c;
    if (prepare_direct(scene_, hit, sp, material, sampler, DirectWeight::Mis, &shadow, &c)) {
      l.nee.set(lane, l.beta.get(lane) * c);
      shadow_.push(lane, shadow.o, shadow.d, shadow.t_far);
    }
  }
  if (depth >= settings_.max_depth) {
    l.set_sampler(lane, sampler);
    l.role[lane] = kRoleEnded;
    return;
  }
  // Sample the next direction from the BSDF (a dielectric picks one branch).
  const auto d = sample_direction(material, hit, sp, wo_world, sampler);
  l.set_sampler(lane, sampler);
  if (!d) {
    l.role[lane] = kRoleEnded;
    return;
  }
  const BsdfSample& s = d->bsdf;
  const float eta = settings_.eta_scaling ? s.eta_ratio * s.eta_ratio : 1.0f;
  l.beta.set(lane, l.beta.get(lane) * (s.weight * eta));
  l.rr.set(lane, l.rr.get(lane) * s.weight);
  ++l.depth[lane];
  l.prev_p.set(lane, hit.p);
  l.side.set(lane, sp.wo.z > 0 ? sp.frame.n : -sp.frame.n);
  l.bsdf_pdf[lane] = s.pdf;
  l.delta[lane] = s.is_delta() ? 1 : 0;
  const Ray next = spawn_ray(hit, d->wi);
  l.o.set(lane, next.o);
  l.d.set(lane, next.d);
}

// --- 5. Shadow rays --------------------------------------------------------------

void PathBatch::trace_shadows() {
  shadow_.occluded(scene_.bvh(), log_);
  counters_->rays += shadow_.size();
  for (size_t e = 0; e < shadow_.size(); ++e) {
    if (shadow_.blocked(e)) continue;
    const uint32_t lane = shadow_.owner(e);
    lanes_.acc.set(lane, lanes_.acc.get(lane) + lanes_.nee.get(lane));
  }
}

// --- 6. Compaction and the film --------------------------------------------------

void PathBatch::compact() {
  uint32_t lane = 0;
  while (lane < active_) {
    if (lanes_.role[lane] != kRoleEnded) {
      ++lane;
      continue;
    }
    finish(lane);
    const uint32_t last = --active_;
    if (lane != last) lanes_.move(lane, last);
  }
}

void PathBatch::retire(TileBuffer& out) {
  Rings& r = *rings_;
  const uint32_t split = settings_.split;
  while (r.head != r.tail) {
    const Rings::Record& rec = r.record(uint32_t(r.head & r.record_mask));
    if (rec.open != 0) break;
    // The sample's value: its slots in slot order.
    Rgb v = r.slot(rec, 0);
    for (uint32_t k = 1; k < split; ++k) v += r.slot(rec, k);
    // Guarded here rather than in TileBuffer::add: threads share the buffer's counter.
    if (!v.is_finite()) {
      ++counters_->nonfinite;
      v = Rgb{};
    }
    out.add(rec.x, rec.y, rec.replica, v.r, v.g, v.b);
    ++r.head;
    r.slot_head += split;
  }
}

// --- Lane bookkeeping ------------------------------------------------------------

uint32_t PathBatch::new_lane_like(uint32_t lane) {
  const uint32_t j = active_++;
  lanes_.copy(j, lane);
  return j;
}

// The kernels read a vector past a list's end: the tail repeats the scratch lane.
void PathBatch::pad_list(uint32_t* list, uint32_t n) const {
  for (uint32_t i = n; i < n + uint32_t(kLanePadding); ++i) list[i] = capacity_;
}

// The lane's radiance goes to the first slot it owns (and only it adds there).
void PathBatch::deposit(uint32_t lane) {
  PathLanes& l = lanes_;
  Rgb& slot = rings_->slot(l.first_slot[lane], l.slot[lane]);
  slot += l.acc.get(lane);
  l.acc.set(lane, Rgb{});
}

void PathBatch::finish_slots(uint32_t record, uint32_t slots) {
  rings_->record(record).open -= slots;
  reserved_ -= slots;
}

void PathBatch::finish(uint32_t lane) {
  if (lanes_.slots[lane] == 0) return;
  deposit(lane);
  finish_slots(lanes_.record[lane], lanes_.slots[lane]);
}

}  // namespace snell
