#include "integrators/path_lanes.h"

namespace snell {
namespace {

// Every array of the state, once: reset, bytes and copy all walk this list.
template <typename L, typename F>
void for_each_array(L& l, F&& f) {
  f(l.key), f(l.index), f(l.dim), f(l.record), f(l.slot), f(l.slots), f(l.chain), f(l.depth), f(l.px), f(l.py);
  for (auto* c : {&l.beta, &l.rr, &l.acc, &l.nee}) f(c->r), f(c->g), f(c->b);
  for (auto* v : {&l.o, &l.d, &l.p, &l.p_error, &l.ng, &l.ns, &l.prev_p, &l.side}) f(v->x), f(v->y), f(v->z);
  f(l.prim), f(l.type), f(l.t_hit), f(l.shape), f(l.bsdf_pdf), f(l.delta);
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

}  // namespace snell
