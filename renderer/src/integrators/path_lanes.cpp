#include "integrators/path_lanes.h"

namespace snell {
namespace {

// Every array of the state, once: reset, bytes, copy and move walk these lists.
// The arrays a path carries from one iteration to the next:
template <typename L, typename F>
void for_each_lasting(L& l, F&& f) {
  f(l.key), f(l.index), f(l.dim), f(l.record), f(l.first_slot), f(l.slot), f(l.slots), f(l.chain), f(l.role), f(l.depth), f(l.px),
      f(l.py);
  for (auto* c : {&l.beta, &l.rr, &l.acc}) f(c->r), f(c->g), f(c->b);
  for (auto* v : {&l.o, &l.d, &l.prev_p, &l.side}) f(v->x), f(v->y), f(v->z);
  f(l.bsdf_pdf), f(l.delta);
}
// and those of the current hit, rewritten every iteration:
template <typename L, typename F>
void for_each_array(L& l, F&& f) {
  for_each_lasting(l, f);
  for (auto* v : {&l.p, &l.p_error, &l.ng, &l.ns}) f(v->x), f(v->y), f(v->z);
  f(l.nee.r), f(l.nee.g), f(l.nee.b), f(l.prim), f(l.type), f(l.t_hit), f(l.shape);
}

}  // namespace

void PathLanes::reset(size_t n) {
  for_each_array(*this, [n](auto& a) { a.reset(n); });
}

size_t PathLanes::bytes() const {
  size_t b = 0;
  for_each_array(*this, [&b](const auto& a) { b += a.bytes(); });
  return b;
}

void PathLanes::copy(uint32_t to, uint32_t from) {
  for_each_array(*this, [to, from](auto& a) { a[to] = a[from]; });
}

void PathLanes::split_off(uint32_t to, uint32_t from) {
  auto c = [to, from](auto& a) { a[to] = a[from]; };
  c(key), c(dim), c(record), c(first_slot), c(chain), c(depth), c(slots), c(rr.r), c(rr.g), c(rr.b), c(d.x), c(d.y), c(d.z);
  for (auto* v : {&p, &p_error, &ng, &ns}) c(v->x), c(v->y), c(v->z);
  c(shape), c(prim), c(type), c(t_hit);
  acc.set(to, Rgb{});
}

void PathLanes::move(uint32_t to, uint32_t from) {
  for_each_lasting(*this, [to, from](auto& a) { a[to] = a[from]; });
}

}  // namespace snell
