// The state of a batch of paths, one array per field (structure of arrays), so
// that the shading kernels read and write whole vectors of lanes.
#pragma once

#include <cstdint>

#include "core/lanes.h"
#include "core/sampler.h"
#include "scene/hit.h"

namespace snell {

// What a lane does in the current iteration, once its ray is traced.
enum LaneRole : uint32_t {
  kRoleEnded = 0,     // the path is over: compaction removes the lane
  kRoleMiss,          // its ray left the scene (the environment is added by scalar code)
  kRoleChain,         // camera segment at a surface (scalar code: branches, or the split)
  kRoleContinue,      // has its next ray already (a specular branch of the camera segment)
  kRoleDiffuse,       // to shade at a diffuse vertex (kernel)
  kRoleSpecular,      // to shade at a smooth conductor or dielectric (kernel)
  kRoleGlossy,        // to shade at a rough conductor (kernel)
  kRoleScalarShade,   // to shade by the scalar code (a rough conductor, or lights the kernels do not cover)
};

struct PathLanes {
  // The lane's sampler: Sampler::resume(key, index, dim).
  LaneArray<uint64_t> key, index;
  LaneArray<uint32_t> dim;
  // Whose radiance the lane carries: a sample record, the first of its
  // first-bounce slots (0 .. split-1 within the sample) and how many.
  LaneArray<uint32_t> record, slot, slots;
  // The record's first_slot (the ring index of its slot 0), kept by the lane
  // too: a deposit then loads the slot alone, not the record first (the two
  // dependent loads were 2.3% of a render's samples, Cornell box, split 1).
  LaneArray<uint32_t> first_slot;
  LaneArray<uint32_t> chain;  // 1: the camera segment, before the first diffuse or glossy hit
  LaneArray<uint32_t> role;   // LaneRole: what the lane does in this iteration
  LaneArray<uint32_t> depth;  // segments traced so far
  LaneArray<int32_t> px, py;  // the pixel
  RgbLanes beta;  // throughput, radiance scaling included
  RgbLanes rr;    // throughput without the eta^2 factors, for Russian roulette
  RgbLanes acc;   // radiance gathered for the lane's first slot
  RgbLanes nee;   // this vertex's light sample, added if its shadow ray is unblocked
  Vec3Lanes o, d;  // the ray traced next (d is unit)
  // The hit of the last ray: Embree's primitive, then the reconstructed surface.
  LaneArray<uint32_t> prim;
  LaneArray<uint32_t> type;  // GeometryType
  LaneArray<float> t_hit;
  Vec3Lanes p, p_error, ng, ns;
  LaneArray<uint32_t> shape;
  // The vertex the ray left, for the MIS weight of an emitter it meets.
  Vec3Lanes prev_p, side;
  LaneArray<float> bsdf_pdf;
  LaneArray<uint32_t> delta;  // 1: the BSDF sample was a delta lobe

  void reset(size_t n);
  size_t bytes() const;
  // Lane `to` becomes a copy of lane `from`.
  void copy(uint32_t to, uint32_t from);
  // The same for the fields that outlive an iteration (not the last hit and
  // its light sample, which the next one recomputes): compaction's move.
  void move(uint32_t to, uint32_t from);
  // The same for a first-bounce continuation of lane `from`, which shades at
  // its hit and sets its sampler, slot, throughput and role itself.
  void split_off(uint32_t to, uint32_t from);

  Sampler sampler(uint32_t i) const { return Sampler::resume(key[i], index[i], dim[i]); }
  void set_sampler(uint32_t i, const Sampler& s) {
    key[i] = s.scramble_key();
    index[i] = s.index();
    dim[i] = s.dimension();
  }
  SurfaceHit hit(uint32_t i) const {
    SurfaceHit h;
    h.p = p.get(i);
    h.p_error = p_error.get(i);
    h.ng = ng.get(i);
    h.ns = ns.get(i);
    h.t = t_hit[i];
    h.shape = shape[i];
    h.prim = prim[i];
    h.type = GeometryType(type[i]);
    return h;
  }
  void set_hit(uint32_t i, const SurfaceHit& h) {
    p.set(i, h.p);
    p_error.set(i, h.p_error);
    ng.set(i, h.ng);
    ns.set(i, h.ns);
    t_hit[i] = h.t;
    shape[i] = h.shape;
    prim[i] = h.prim;
    type[i] = uint8_t(h.type);
  }
};

}  // namespace snell
