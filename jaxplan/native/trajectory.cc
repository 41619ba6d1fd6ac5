// The fusion's path stage after the search, as an XLA FFI handler (CPU), batched over lanes:
// redundant-node removal (jaxplan.path.prune_path), smoothing (jaxplan.path.smooth_path in its
// "segmented" and "none" modes) and trajectory points (jaxplan.path.resample), bit for bit.
//
// Every float32 operation is the JAX code's, in its order (the library builds with
// -ffp-contract=off, so no product is fused into an add; the JAX side rounds every product that
// feeds an add, so XLA fuses none either). Where the JAX code reduces (a min, an any) the kernel
// visits fewer cells, never other values:
//   * line of sight: the JAX test runs the slab test against every cell (or against windows
//     along the segment, on maps over 64 x 64 cells with clear_cap > clearance: the same
//     answer); the kernel runs the same slab test on the cells whose grown box can reach the
//     segment (a superset, with a margin of one cell) and stops at the first hit;
//   * clearance with a cap: the same (2m+1)^2 window around the point's cell as the JAX code
//     (around the nearest map cell, for a point outside the map);
//   * arc lengths: jaxplan.path.prefix_sums' order on the valid points only (the padded tail
//     adds zeros), and jaxplan.path.search_right's binary search, the padded tail read as the
//     last valid arc length, as the JAX code clamps it.
// Work per lane grows with the path (its cells, key nodes, turns and trajectory points), not
// with the buffers' capacities, where the JAX code pays for the capacities under vmap.
//
// On a cost map (a cost input of the map's shape; an empty (0, 0) one on binary maps) the
// shortcuts and turn curves are also held to jaxplan.path's costs (jaxplan/path/_costs.py): a
// segment's integrated cost from its crossings with the cell boundaries, sorted, the pieces'
// length * cost summed in jaxplan.path.block_sum's order (BlockSum), the grid path's costs from
// its start in prefix_sums' order; the same parameters, pieces and sums as the JAX code.
//
// Batching: as close.cc (broadcast.h); every input has the batch's R leading axes. Lanes are
// spread over the lane pool (pool.h).
//
// A second handler gives jaxplan.path's least clearance of a point set (the trajectory's, in the
// plan metrics): a min over the same squares' distances as the JAX code, so the same value.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "broadcast.h"
#include "convert.h"
#include "f32.h"  // Norm, SquareGap, Menger: the float32 formulas of jaxplan/_f32.py
#include "pool.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;
using jaxplan_native::ToInt32;

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr int64_t kPrefixBlock = 16;  // jaxplan.path.PREFIX_BLOCK

struct Pt {
  float r, c;
};


struct Map {
  const uint8_t* occ;
  int64_t h, w;
  bool Obstacle(int64_t r, int64_t c) const { return r >= 0 && r < h && c >= 0 && c < w && occ[r * w + c] != 0; }
};

// jaxplan.grid.square_distance from p to the unit square centred on (cr, cc).
inline float SquareDistance(Pt p, float cr, float cc) { return Norm(SquareGap(p.r - cr), SquareGap(p.c - cc)); }

// jaxplan.path._box_hits for one centre: whether segment a -> b meets [c - half, c + half].
inline bool BoxHit(float cr, float cc, Pt a, Pt b, float half) {
  const float lo[2] = {cr - half, cc - half}, hi[2] = {cr + half, cc + half};
  const float av[2] = {a.r, a.c}, d[2] = {b.r - a.r, b.c - a.c};
  float tmin = -kInf, tmax = kInf;
  for (int k = 0; k < 2; ++k) {
    if (std::fabs(d[k]) < 1e-12f) {
      if (!(av[k] >= lo[k] && av[k] <= hi[k])) return false;
      continue;  // this axis: t from -inf to inf
    }
    const float inv = 1.0f / d[k];  // jaxplan.path._box_hits multiplies by the reciprocal
    const float t1 = (lo[k] - av[k]) * inv;
    const float t2 = (hi[k] - av[k]) * inv;
    tmin = Max(tmin, Min(t1, t2));
    tmax = Min(tmax, Max(t1, t2));
  }
  return Max(tmin, 0.0f) <= Min(tmax, 1.0f);
}

// jaxplan.path.segment_free: no obstacle's box grown to `half` meets a -> b. The cells tested
// are those whose centre lies within half + 1 (per axis) of the segment: every cell whose box
// can meet it.
bool SegmentFree(const Map& m, Pt a, Pt b, float half) {
  const double pad = static_cast<double>(half) + 1.0;
  const double ar = a.r, ac = a.c, dr = static_cast<double>(b.r) - ar, dc = static_cast<double>(b.c) - ac;
  const int64_t r0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(std::min(ar, ar + dr) - pad)));
  const int64_t r1 = std::min<int64_t>(m.h - 1, static_cast<int64_t>(std::ceil(std::max(ar, ar + dr) + pad)));
  for (int64_t r = r0; r <= r1; ++r) {
    double t0 = 0.0, t1 = 1.0;  // the part of the segment within pad rows of r
    if (std::fabs(dr) > 1e-9) {
      t0 = (static_cast<double>(r) - pad - ar) / dr;
      t1 = (static_cast<double>(r) + pad - ar) / dr;
      if (t0 > t1) std::swap(t0, t1);
      t0 = std::max(t0, 0.0);
      t1 = std::min(t1, 1.0);
      if (t0 > t1) continue;
    }
    const double ca = ac + dc * t0, cb = ac + dc * t1;
    const int64_t c0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(std::min(ca, cb) - pad)));
    const int64_t c1 = std::min<int64_t>(m.w - 1, static_cast<int64_t>(std::ceil(std::max(ca, cb) + pad)));
    const uint8_t* row = m.occ + r * m.w;
    for (int64_t c = c0; c <= c1; ++c) {
      if (row[c] && BoxHit(static_cast<float>(r), static_cast<float>(c), a, b, half)) return false;
    }
  }
  return true;
}

// jaxplan.path._capped_clearance: min(distance to the nearest obstacle square, cap) from the
// window of half-side wm around the map cell nearest p's cell.
float CappedClearance(const Map& m, Pt p, int64_t wm, float cap) {
  const int64_t cr = std::clamp<int64_t>(ToInt32(std::floor(p.r + 0.5f)), 0, m.h - 1);
  const int64_t cc = std::clamp<int64_t>(ToInt32(std::floor(p.c + 0.5f)), 0, m.w - 1);
  float best = kInf;
  for (int64_t r = cr - wm; r <= cr + wm; ++r) {
    for (int64_t c = cc - wm; c <= cc + wm; ++c) {
      if (m.Obstacle(r, c)) best = Min(best, SquareDistance(p, static_cast<float>(r), static_cast<float>(c)));
    }
  }
  return Min(best, cap);
}

// jaxplan.path.point_clearance without a cap: the nearest obstacle square (inf on an empty map).
// Over the rings of cells around p's cell that hold map cells, until no further ring can be
// nearer; for a point that is not finite, or so far out that its cell is not within half a cell
// of it, a min over every cell (NaN-propagating, as jnp.min: a NaN point gives NaN).
float ExactClearance(const Map& m, Pt p) {
  constexpr float kFar = 4194304.0f;  // 2^22: float32 still resolves half a cell out to here
  if (!(std::fabs(p.r) < kFar && std::fabs(p.c) < kFar)) {
    float best = kInf;
    for (int64_t r = 0; r < m.h; ++r) {
      for (int64_t c = 0; c < m.w; ++c) {
        if (!m.Obstacle(r, c)) continue;
        const float d = SquareDistance(p, static_cast<float>(r), static_cast<float>(c));
        best = d == d ? Min(best, d) : d;
        if (best != best) return best;
      }
    }
    return best;
  }
  const int64_t cr = static_cast<int64_t>(std::floor(p.r + 0.5f));
  const int64_t cc = static_cast<int64_t>(std::floor(p.c + 0.5f));
  // the first ring that reaches the map (the Chebyshev distance to it) and the last one
  const int64_t near = std::max({int64_t{0}, -cr, cr - (m.h - 1), -cc, cc - (m.w - 1)});
  const int64_t far = std::max({std::abs(cr), std::abs(cr - m.h + 1), std::abs(cc), std::abs(cc - m.w + 1)}) + 1;
  float best = kInf;
  for (int64_t ring = near; ring <= far; ++ring) {
    // a square in ring R is at least R - 1 from p (p lies within 0.5 of its cell's centre)
    if (static_cast<float>(ring - 1) > best) break;
    const int64_t r_lo = std::max<int64_t>(cr - ring, 0), r_hi = std::min<int64_t>(cr + ring, m.h - 1);
    for (int64_t r = r_lo; r <= r_hi; ++r) {
      const bool edge = r == cr - ring || r == cr + ring;
      if (edge) {  // the whole row of the ring within the map
        const int64_t c_lo = std::max<int64_t>(cc - ring, 0), c_hi = std::min<int64_t>(cc + ring, m.w - 1);
        for (int64_t c = c_lo; c <= c_hi; ++c) {
          if (m.Obstacle(r, c)) best = Min(best, SquareDistance(p, static_cast<float>(r), static_cast<float>(c)));
        }
      } else {  // its two side cells
        for (const int64_t c : {cc - ring, cc + ring}) {
          if (m.Obstacle(r, c)) best = Min(best, SquareDistance(p, static_cast<float>(r), static_cast<float>(c)));
        }
      }
    }
  }
  return best;
}

// How a clearance is computed: capped at `cap` from the window of half-side max(ceil(cap), 1)
// (jaxplan.path._clearances), or exact (cap < 0).
struct ClearRule {
  float cap;
  int64_t window;
  explicit ClearRule(float c)
      : cap(c), window(c >= 0.0f ? std::max<int64_t>(static_cast<int64_t>(std::ceil(c)), 1) : 0) {}
  float operator()(const Map& m, Pt p) const { return cap >= 0.0f ? CappedClearance(m, p, window, cap) : ExactClearance(m, p); }
};

struct Settings {
  int64_t p, q, t, samples;  // node capacity, dense points, trajectory capacity, samples per turn
  bool none;                 // smoothing mode "none" (else "segmented")
  ClearRule clear;           // the smoothing's clearance checks
};

// Inclusive prefix sums of x[0 .. len) in jaxplan.path.prefix_sums' order, written to out[i]
// for i < k, where x[i] = 0 for i >= k (only x[0 .. k) is read). Level `depth` of the recursion
// keeps its block totals and their prefix sums in tmp[2 * depth] and tmp[2 * depth + 1]; the
// outer vector is sized for every level before the first one is used (growing it inside the
// recursion would move the rows that a caller's frame still points into).
void PrefixSums(const float* x, int64_t len, int64_t k, float* out, size_t depth, std::vector<std::vector<float>>& tmp) {
  if (k <= 0) return;
  if (len <= kPrefixBlock) {
    out[0] = x[0];
    for (int64_t i = 1; i < k; ++i) out[i] = out[i - 1] + x[i];
    return;
  }
  if (depth == 0) {
    size_t levels = 0;
    for (int64_t l = len; l > kPrefixBlock; l = (l + kPrefixBlock - 1) / kPrefixBlock) ++levels;
    if (tmp.size() < 2 * levels) tmp.resize(2 * levels);
  }
  const int64_t nb = (len + kPrefixBlock - 1) / kPrefixBlock, kb = (k + kPrefixBlock - 1) / kPrefixBlock;
  std::vector<float>& tot = tmp.at(2 * depth);
  std::vector<float>& before = tmp.at(2 * depth + 1);
  tot.resize(kb);
  before.resize(kb);
  for (int64_t b = 0; b < kb; ++b) {  // running sums within each block (the zeros past k add nothing)
    const int64_t i0 = b * kPrefixBlock, i1 = std::min(k, i0 + kPrefixBlock);
    out[i0] = x[i0];
    for (int64_t i = i0 + 1; i < i1; ++i) out[i] = out[i - 1] + x[i];
    tot[b] = out[i1 - 1];
  }
  PrefixSums(tot.data(), nb, kb, before.data(), depth + 1, tmp);
  for (int64_t i = 0; i < k; ++i) {
    const int64_t b = i / kPrefixBlock;
    out[i] = (b == 0 ? 0.0f : before[b - 1]) + out[i];
  }
}

// jaxplan.path.block_sum of n values, of which x holds the first x.size() (the rest are zeros,
// which add nothing); x is overwritten.
float BlockSum(std::vector<float>& x, int64_t n) {
  int64_t k = static_cast<int64_t>(x.size());
  while (n > kPrefixBlock) {  // each block's total into x[b] (block b reads from x[16 b] on)
    const int64_t kb = (k + kPrefixBlock - 1) / kPrefixBlock;
    for (int64_t b = 0; b < kb; ++b) {
      const int64_t i0 = b * kPrefixBlock, i1 = std::min(k, i0 + kPrefixBlock);
      float total = x[i0];
      for (int64_t i = i0 + 1; i < i1; ++i) total = total + x[i];
      x[b] = total;
    }
    k = kb;
    n = (n + kPrefixBlock - 1) / kPrefixBlock;
  }
  if (k == 0) return 0.0f;
  float total = x[0];
  for (int64_t i = 1; i < k; ++i) total = total + x[i];
  return total;
}

// A cost map (cost == nullptr: a binary map) and the factor 1 + tolerance of its checks.
struct Costs {
  const float* cost;
  int64_t h, w;
  float factor;
};

// jaxplan.path._costs._crossings on one axis: appends to t the parameters in (0, 1) of the
// first `lines` boundaries k + 0.5 from floor(min(p0, p1) + 0.5) on; returns whether the next
// one is crossed too. Boundaries more than a cell beyond max(p0, p1) cannot be crossed.
bool Crossings(float p0, float p1, int64_t lines, std::vector<float>& t) {
  const float d = p1 - p0;
  if (!(d != 0.0f)) return false;
  const float inv = 1.0f / d, k0 = std::floor(Min(p0, p1) + 0.5f), hi = Max(p0, p1) + 1.0f;
  for (int64_t j = 0; j <= lines; ++j) {
    const float v = (k0 + static_cast<float>(j)) + 0.5f;
    if (v > hi) break;
    const float tj = (v - p0) * inv;
    if (tj > 0.0f && tj < 1.0f) {
      if (j == lines) return true;
      t.push_back(tj);
    }
  }
  return false;
}

struct CostScratch {
  std::vector<float> t, part;
};

// jaxplan.path.segment_cost_checked: the integrated cost of a -> b, *over set when an axis
// crosses more than `lines` boundaries.
float SegmentCost(const Costs& cm, Pt a, Pt b, int64_t lines, CostScratch& cs, bool* over) {
  std::vector<float>& t = cs.t;
  t.clear();
  t.push_back(0.0f);
  const bool over_r = Crossings(a.r, b.r, lines, t);
  const bool over_c = Crossings(a.c, b.c, lines, t);
  *over = over_r || over_c;
  std::sort(t.begin() + 1, t.end());
  t.push_back(1.0f);
  const float dr = b.r - a.r, dc = b.c - a.c, len = Norm(dr, dc);
  std::vector<float>& part = cs.part;
  part.clear();
  for (size_t i = 0; i + 1 < t.size(); ++i) {
    const float piece = (t[i + 1] - t[i]) * len;
    const float tm = (t[i] + t[i + 1]) * 0.5f;
    const float fr = std::floor((a.r + tm * dr) + 0.5f), fc = std::floor((a.c + tm * dc) + 0.5f);
    const int64_t r = static_cast<int64_t>(Min(Max(fr, 0.0f), static_cast<float>(cm.h - 1)));
    const int64_t c = static_cast<int64_t>(Min(Max(fc, 0.0f), static_cast<float>(cm.w - 1)));
    part.push_back(piece > 0.0f ? piece * cm.cost[r * cm.w + c] : 0.0f);
  }
  return BlockSum(part, 2 * lines + 1);
}

// jaxplan.path.segment_cost: inf where the segment crosses more than `lines` boundaries.
float SegmentCostOrInf(const Costs& cm, Pt a, Pt b, int64_t lines, CostScratch& cs) {
  bool over = false;
  const float v = SegmentCost(cm, a, b, lines, cs, &over);
  return over ? kInf : v;
}

struct Scratch {
  std::vector<int32_t> cells;  // the grid path after remove_collinear, (row, col) pairs
  std::vector<float> along;    // on a cost map: the grid path's cost from its start to each of those cells
  std::vector<float> moves, moves_sum;
  std::vector<Pt> curve, dense, out;
  std::vector<float> seg, s, curve_cost;
  std::vector<std::vector<float>> tmp;
  CostScratch cs;
};

struct Result {
  int32_t* nodes;  // (P, 2)
  int32_t* n_nodes;
  float* traj;  // (T, 2)
  int32_t* n_traj;
  float* length;
  float* curvature;  // (T,)
  bool* overflow;
  int32_t* n_sharp;
};

// prune_path: remove_collinear, then shortcut. Writes the key nodes (-1 padded) and their count.
// On a cost map a shortcut also costs at most cm.factor times the grid path it replaces.
int64_t Prune(const Map& m, const Costs& cm, const Settings& st, const int32_t* path, int64_t n, float clearance,
              Scratch& s, int32_t* nodes_out) {
  const int64_t p = st.p;
  n = std::clamp<int64_t>(n, 0, p);
  const bool weighted = cm.cost != nullptr;
  if (weighted && p > 1) {  // jaxplan.path.move_costs: the moves' costs, then their prefix sums
    std::vector<float>& moves = s.moves;
    const int64_t k = std::max<int64_t>(n - 1, 0);
    moves.assign(std::max<int64_t>(k, 1), 0.0f);
    for (int64_t i = 0; i < k; ++i) {
      const Pt a{static_cast<float>(path[2 * i]), static_cast<float>(path[2 * i + 1])};
      const Pt b{static_cast<float>(path[2 * i + 2]), static_cast<float>(path[2 * i + 3])};
      bool over = false;
      moves[i] = SegmentCost(cm, a, b, 1, s.cs, &over);
    }
    s.moves_sum.assign(std::max<int64_t>(k, 1), 0.0f);
    PrefixSums(moves.data(), p - 1, k, s.moves_sum.data(), 0, s.tmp);
  }
  auto cost_to = [&](int64_t i) { return i == 0 ? 0.0f : s.moves_sum[i - 1]; };
  std::vector<int32_t>& cells = s.cells;
  cells.clear();
  s.along.clear();
  for (int64_t i = 0; i < n; ++i) {
    bool keep = true;
    if (i > 0 && i < n - 1) {
      const int32_t* a = path + 2 * (i - 1);
      const int32_t* b = path + 2 * i;
      const int32_t* c = path + 2 * (i + 1);
      keep = !(b[0] - a[0] == c[0] - b[0] && b[1] - a[1] == c[1] - b[1]);
    }
    if (keep) {
      cells.push_back(path[2 * i]);
      cells.push_back(path[2 * i + 1]);
      if (weighted) s.along.push_back(cost_to(i));
    }
  }
  const int64_t n1 = static_cast<int64_t>(cells.size()) / 2;
  const float half = 0.5f + clearance;
  int64_t last = 0, count = 0;
  for (int64_t i = 0; i < n1; ++i) {
    bool keep = true;
    if (i > 0 && i < n1 - 1) {
      const Pt a{static_cast<float>(cells[2 * last]), static_cast<float>(cells[2 * last + 1])};
      const Pt b{static_cast<float>(cells[2 * (i + 1)]), static_cast<float>(cells[2 * (i + 1) + 1])};
      keep = !SegmentFree(m, a, b, half);
      if (!keep && weighted) {
        const float budget = cm.factor * (s.along[i + 1] - s.along[last]);
        keep = !(SegmentCostOrInf(cm, a, b, std::max(cm.h, cm.w), s.cs) <= budget);
      }
      if (keep) last = i;
    }
    if (keep) {
      nodes_out[2 * count] = cells[2 * i];
      nodes_out[2 * count + 1] = cells[2 * i + 1];
      ++count;
    }
  }
  for (int64_t i = count; i < p; ++i) nodes_out[2 * i] = nodes_out[2 * i + 1] = -1;
  return count;
}

// smooth_path: the dense polyline's valid points into s.dense (the JAX buffer's first
// n_points rows); returns n_points, the turns kept sharp in *n_sharp.
// On a cost map a turn's curve also costs at most cm.factor times the straight A -> node -> C.
int64_t Smooth(const Map& m, const Costs& cm, const Settings& st, const int32_t* nodes, int64_t n, float clearance,
               float trim, const float* tt, Scratch& s, int32_t* n_sharp) {
  // key = fill_tail(nodes, n): rows past n repeat row n - 1 (row 0, -1 padded, when n = 0)
  auto key = [&](int64_t i) {
    const int64_t j = std::min(i, std::max<int64_t>(n - 1, 0));
    return Pt{static_cast<float>(nodes[2 * j]), static_cast<float>(nodes[2 * j + 1])};
  };
  std::vector<Pt>& dense = s.dense;
  dense.clear();
  *n_sharp = 0;
  if (st.none) {  // the polyline itself: n_points = n
    for (int64_t i = 0; i < std::max<int64_t>(n, 1); ++i) dense.push_back(key(i));
    return n;
  }
  const int64_t S = st.samples;
  dense.push_back(key(0));
  std::vector<Pt>& curve = s.curve;
  curve.resize(S);
  for (int64_t j = 1; j + 1 < n; ++j) {
    const Pt k = key(j), pv = key(j - 1), nx = key(j + 1);
    const float l_in = Norm(k.r - pv.r, k.c - pv.c), l_out = Norm(nx.r - k.r, nx.c - k.c);
    const float a_in = Min(trim, 0.5f * l_in) / Max(l_in, 1e-9f);
    const float a_out = Min(trim, 0.5f * l_out) / Max(l_out, 1e-9f);
    const Pt pa{k.r + a_in * (pv.r - k.r), k.c + a_in * (pv.c - k.c)};
    const Pt pc{k.r + a_out * (nx.r - k.r), k.c + a_out * (nx.c - k.c)};
    for (int64_t i = 0; i < S; ++i) {
      const float t = tt[i], u = 1.0f - t;
      const float w0 = u * u, w1 = 2.0f * t * u, w2 = t * t;
      curve[i] = Pt{w0 * pa.r + w1 * k.r + w2 * pc.r, w0 * pa.c + w1 * k.c + w2 * pc.c};
    }
    // _curve_clear: every sample's clearance > clearance + half the largest gap
    float gmax = 0.0f;
    for (int64_t i = 0; i + 1 < S; ++i) {
      gmax = Max(gmax, Norm(curve[i + 1].r - curve[i].r, curve[i + 1].c - curve[i].c));
    }
    const float need = clearance + 0.5f * gmax;
    bool ok = true;
    for (int64_t i = 0; i < S && ok; ++i) ok = st.clear(m, curve[i]) > need;
    if (ok && cm.cost != nullptr) {  // jaxplan.path._smooth._curve_cheap
      const int64_t lines = std::max(cm.h, cm.w);
      const float straight = SegmentCostOrInf(cm, pa, k, lines, s.cs) + SegmentCostOrInf(cm, k, pc, lines, s.cs);
      std::vector<float>& cc = s.curve_cost;
      cc.clear();
      bool over = false;
      for (int64_t i = 0; i + 1 < S && !over; ++i) cc.push_back(SegmentCost(cm, curve[i], curve[i + 1], 2, s.cs, &over));
      ok = !over && BlockSum(cc, std::max<int64_t>(S - 1, 1)) <= cm.factor * straight;
    }
    if (ok) {
      dense.insert(dense.end(), curve.begin(), curve.end());
    } else {
      ++*n_sharp;
      for (int64_t i = 0; i < S; ++i) {  // the straight A -> node -> C
        const float t = tt[i], s2 = 2.0f * t;
        dense.push_back(t < 0.5f ? Pt{pa.r + s2 * (k.r - pa.r), pa.c + s2 * (k.c - pa.c)}
                                 : Pt{k.r + (s2 - 1.0f) * (pc.r - k.r), k.c + (s2 - 1.0f) * (pc.c - k.c)});
      }
    }
  }
  dense.push_back(key(std::max<int64_t>(n - 1, 1)));  // the dense buffer's row 1 + (n - 2) * S
  return 2 + std::max<int64_t>(n - 2, 0) * S;
}

// jaxplan.path.menger_curvature of out[0 .. m) into curv[0 .. t) (0 at the ends and the tail).
void Curvature(const std::vector<Pt>& out, int64_t m, int64_t t, float* curv) {
  for (int64_t i = 0; i < t; ++i) curv[i] = 0.0f;
  for (int64_t i = 1; i + 1 < m; ++i) {
    const Pt a = out[i - 1], b = out[i], c = out[i + 1];
    curv[i] = Menger(a.r, a.c, b.r, b.c, c.r, c.c);
  }
}

// resample of s.dense (n_dense valid points of the Q-row buffer) at `spacing`.
void Resample(const Settings& st, int64_t n_dense, float spacing, Scratch& s, const Result& res, int64_t lane) {
  std::vector<Pt>& pts = s.dense;  // fill_tail: rows past n_dense repeat row n_dense - 1
  const int64_t q = st.q, last = std::max<int64_t>(n_dense - 1, 0);
  auto pt = [&](int64_t i) { return pts[std::min(i, last)]; };
  std::vector<float>& seg = s.seg;
  seg.assign(last, 0.0f);
  for (int64_t i = 0; i < last; ++i) seg[i] = Norm(pts[i + 1].r - pts[i].r, pts[i + 1].c - pts[i].c);
  std::vector<float>& arc = s.s;  // s[0 .. last]; s[i > last] = s[last]
  arc.assign(last + 1, 0.0f);
  PrefixSums(seg.data(), q - 1, last, arc.data() + 1, 0, s.tmp);
  const float total = arc[last];
  auto arc_at = [&](int64_t i) { return arc[std::min(i, last)]; };
  const int32_t n_full = ToInt32(std::floor(total * (1.0f / spacing) + 1e-6f));
  const float full = static_cast<float>(n_full) * spacing;
  const bool extra = (total - full) > 0.001f * spacing;
  // int32 arithmetic, wrapping as XLA's does (a spacing that overflows it is invalid anyway)
  const int64_t need = static_cast<int32_t>(static_cast<uint32_t>(n_full) + 1u + (extra ? 1u : 0u));
  const int64_t t = st.t, m = std::min(need, t);
  int levels = 1;
  while ((int64_t{1} << levels) < q + 1) ++levels;  // ceil(log2(Q + 1))
  std::vector<Pt>& out = s.out;
  out.assign(std::max<int64_t>(m, 1), Pt{0.0f, 0.0f});
  for (int64_t j = 0; j < std::max<int64_t>(m, 1); ++j) {
    float sj = j == need - 1 ? total : static_cast<float>(j) * spacing;
    sj = Min(sj, total);
    int64_t lo = 0, hi = q;  // jaxplan.path.search_right
    for (int it = 0; it < levels; ++it) {
      const int64_t mid = (lo + hi) / 2;
      if (sj < arc_at(std::min(mid, q - 1))) {
        hi = mid;
      } else {
        lo = mid;
      }
    }
    const int64_t idx = std::clamp<int64_t>(hi - 1, 0, std::max<int64_t>(q - 2, 0));
    const float seg_len = idx < last ? seg[idx] : 0.0f;
    const float frac = seg_len > 0.0f ? (sj - arc_at(idx)) / seg_len : 0.0f;
    const float f = std::min(std::max(frac, 0.0f), 1.0f);
    const Pt a = pt(idx), b = pt(idx + 1);
    out[j] = Pt{a.r + f * (b.r - a.r), a.c + f * (b.c - a.c)};
  }
  float* traj = res.traj + lane * 2 * t;
  for (int64_t j = 0; j < t; ++j) {
    const Pt v = out[std::min(j, std::max<int64_t>(m - 1, 0))];
    traj[2 * j] = v.r;
    traj[2 * j + 1] = v.c;
  }
  Curvature(out, m, t, res.curvature + lane * t);
  res.n_traj[lane] = static_cast<int32_t>(m);
  res.length[lane] = total;
  res.overflow[lane] = need > t;
}

using jaxplan_native::Broadcast;
using jaxplan_native::Offset;

ffi::Error TrajectoryImpl(ffi::AnyBuffer occ, ffi::Buffer<ffi::S32> path, ffi::Buffer<ffi::S32> path_len,
                          ffi::Buffer<ffi::F32> clearance, ffi::Buffer<ffi::F32> trim, ffi::Buffer<ffi::F32> spacing,
                          ffi::Buffer<ffi::F32> samples_t, ffi::Buffer<ffi::F32> cost,
                          ffi::Buffer<ffi::F32> tolerance, int64_t mode, float clear_cap,
                          ffi::ResultBuffer<ffi::S32> nodes, ffi::ResultBuffer<ffi::S32> n_nodes,
                          ffi::ResultBuffer<ffi::F32> traj, ffi::ResultBuffer<ffi::S32> n_traj,
                          ffi::ResultBuffer<ffi::F32> length, ffi::ResultBuffer<ffi::F32> curvature,
                          ffi::ResultBuffer<ffi::PRED> overflow, ffi::ResultBuffer<ffi::S32> n_sharp) {
  const char* kName = "jaxplan native trajectory: ";
  if (occ.element_type() != ffi::DataType::PRED && occ.element_type() != ffi::DataType::U8) {
    return ffi::Error::InvalidArgument(std::string(kName) + "occ must be bool or uint8");
  }
  const auto ndims = nodes->dimensions();
  if (ndims.size() < 2 || ndims[ndims.size() - 1] != 2) {
    return ffi::Error::InvalidArgument(std::string(kName) + "the nodes output must be (..., P, 2)");
  }
  const size_t r = ndims.size() - 2;
  const std::vector<int64_t> batch(ndims.begin(), ndims.begin() + r);
  const auto tdims = traj->dimensions();
  const auto idims = occ.dimensions();
  if (idims.size() != r + 2 || tdims.size() != r + 2 || samples_t.dimensions().size() != r + 1) {
    return ffi::Error::InvalidArgument(std::string(kName) + "inputs and outputs differ in rank");
  }
  const int64_t p = ndims[r], samples = samples_t.dimensions()[r];
  const Settings st{p, 2 + std::max<int64_t>(p - 2, 0) * samples, tdims[r], samples, mode == 1, ClearRule(clear_cap)};
  if (mode != 0 && mode != 1) return ffi::Error::InvalidArgument(std::string(kName) + "mode must be 0 or 1");
  if (st.t < 1 || st.samples < 1 || st.p < 1) {
    return ffi::Error::InvalidArgument(std::string(kName) + "empty node, sample or trajectory buffers");
  }
  const int64_t h = idims[r], w = idims[r + 1];
  Broadcast b_occ, b_path, b_len, b_clear, b_trim, b_spacing, b_t, b_cost, b_tol;
  const std::vector<int64_t> none, map{h, w}, pair{st.p, 2}, ts{st.samples};
  const char* k = "trajectory";
  ffi::Error e = jaxplan_native::MakeBroadcast(k, "occ", idims, r + 2, batch, map, &b_occ);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "path", path.dimensions(), r + 2, batch, pair, &b_path);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "path_len", path_len.dimensions(), r, batch, none, &b_len);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "clearance", clearance.dimensions(), r, batch, none, &b_clear);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "trim", trim.dimensions(), r, batch, none, &b_trim);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "spacing", spacing.dimensions(), r, batch, none, &b_spacing);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "samples", samples_t.dimensions(), r + 1, batch, ts, &b_t);
  if (e.failure()) return e;
  const auto cdims = cost.dimensions();
  const bool weighted = cdims.size() == r + 2 && !(cdims[r] == 0 && cdims[r + 1] == 0);
  const std::vector<int64_t> empty{0, 0};
  e = jaxplan_native::MakeBroadcast(k, "cost", cdims, r + 2, batch, weighted ? map : empty, &b_cost);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "tolerance", tolerance.dimensions(), r, batch, none, &b_tol);
  if (e.failure()) return e;
  const int64_t lanes = jaxplan_native::Lanes(batch);
  if (lanes == 0) return ffi::Error::Success();
  if (h < 1 || w < 1) return ffi::Error::InvalidArgument(std::string(kName) + "empty map");

  const uint8_t* occ_data = static_cast<const uint8_t*>(occ.untyped_data());
  const Result res{nodes->typed_data(),     n_nodes->typed_data(),   traj->typed_data(),
                   n_traj->typed_data(),    length->typed_data(),    curvature->typed_data(),
                   reinterpret_cast<bool*>(overflow->typed_data()), n_sharp->typed_data()};
  const int64_t work = lanes * (4 * st.p + st.t);
  const std::string err = jaxplan_native::RunLanes(
      "trajectory", lanes, 16, jaxplan_native::NumThreads(lanes, work), [&](int64_t i) {
        Scratch& s = jaxplan_native::ThreadScratch<Scratch>();
        const Map m{occ_data + Offset(b_occ, batch, i), h, w};
        const Costs cm{weighted ? cost.typed_data() + Offset(b_cost, batch, i) : nullptr, h, w,
                       1.0f + tolerance.typed_data()[Offset(b_tol, batch, i)]};
        const float clr = clearance.typed_data()[Offset(b_clear, batch, i)];
        int32_t* nodes_out = res.nodes + i * 2 * st.p;
        const int64_t n = Prune(m, cm, st, path.typed_data() + Offset(b_path, batch, i),
                                path_len.typed_data()[Offset(b_len, batch, i)], clr, s, nodes_out);
        res.n_nodes[i] = static_cast<int32_t>(n);
        const int64_t n_dense = Smooth(m, cm, st, nodes_out, n, clr, trim.typed_data()[Offset(b_trim, batch, i)],
                                       samples_t.typed_data() + Offset(b_t, batch, i), s, res.n_sharp + i);
        Resample(st, n_dense, spacing.typed_data()[Offset(b_spacing, batch, i)], s, res, i);
      });
  if (!err.empty()) return ffi::Error(ffi::ErrorCode::kResourceExhausted, err);
  return ffi::Error::Success();
}

// jaxplan.path._min_clearance: the least clearance over the first n points (the rows past n
// repeat row n - 1, and row 0 counts when n < 1), capped at clear_cap (< 0: exact).
ffi::Error MinClearanceImpl(ffi::AnyBuffer occ, ffi::Buffer<ffi::F32> points, ffi::Buffer<ffi::S32> n_points,
                            float clear_cap, ffi::ResultBuffer<ffi::F32> out) {
  const char* kName = "jaxplan native min_clearance: ";
  if (occ.element_type() != ffi::DataType::PRED && occ.element_type() != ffi::DataType::U8) {
    return ffi::Error::InvalidArgument(std::string(kName) + "occ must be bool or uint8");
  }
  const auto odims = out->dimensions();
  const size_t r = odims.size();
  const std::vector<int64_t> batch(odims.begin(), odims.end());
  const auto idims = occ.dimensions(), pdims = points.dimensions();
  if (idims.size() != r + 2 || pdims.size() != r + 2 || pdims[r + 1] != 2 || pdims[r] < 1) {
    return ffi::Error::InvalidArgument(std::string(kName) + "occ must be (..., H, W) and points (..., N, 2)");
  }
  const int64_t h = idims[r], w = idims[r + 1], np_ = pdims[r];
  Broadcast b_occ, b_pts, b_n;
  const std::vector<int64_t> none, map{h, w}, pair{np_, 2};
  const char* k = "min_clearance";
  ffi::Error e = jaxplan_native::MakeBroadcast(k, "occ", idims, r + 2, batch, map, &b_occ);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "points", pdims, r + 2, batch, pair, &b_pts);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast(k, "n", n_points.dimensions(), r, batch, none, &b_n);
  if (e.failure()) return e;
  const int64_t lanes = jaxplan_native::Lanes(batch);
  if (lanes == 0) return ffi::Error::Success();
  if (h < 1 || w < 1) return ffi::Error::InvalidArgument(std::string(kName) + "empty map");
  const ClearRule clear(clear_cap);
  const uint8_t* occ_data = static_cast<const uint8_t*>(occ.untyped_data());
  float* res = out->typed_data();
  const std::string err = jaxplan_native::RunLanes(
      "min_clearance", lanes, 16, jaxplan_native::NumThreads(lanes, lanes * np_), [&](int64_t i) {
        const Map m{occ_data + Offset(b_occ, batch, i), h, w};
        const float* p = points.typed_data() + Offset(b_pts, batch, i);
        const int64_t n = std::clamp<int64_t>(n_points.typed_data()[Offset(b_n, batch, i)], 1, np_);
        float best = kInf;
        for (int64_t j = 0; j < n; ++j) best = Min(best, clear(m, Pt{p[2 * j], p[2 * j + 1]}));
        res[i] = best;
      });
  if (!err.empty()) return ffi::Error(ffi::ErrorCode::kResourceExhausted, err);
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxplanMinClearance, MinClearanceImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::AnyBuffer>()         // map (..., H, W) bool / uint8
                                  .Arg<ffi::Buffer<ffi::F32>>()  // points (..., N, 2)
                                  .Arg<ffi::Buffer<ffi::S32>>()  // valid points (...)
                                  .Attr<float>("clear_cap")      // < 0: exact
                                  .Ret<ffi::Buffer<ffi::F32>>());  // the least clearance (...)

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxplanTrajectory, TrajectoryImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::AnyBuffer>()         // search map (..., H, W) bool / uint8
                                  .Arg<ffi::Buffer<ffi::S32>>()  // grid path (..., P, 2), -1 padded
                                  .Arg<ffi::Buffer<ffi::S32>>()  // path_len (...)
                                  .Arg<ffi::Buffer<ffi::F32>>()  // clearance (...)
                                  .Arg<ffi::Buffer<ffi::F32>>()  // corner trim (...)
                                  .Arg<ffi::Buffer<ffi::F32>>()  // spacing (...)
                                  .Arg<ffi::Buffer<ffi::F32>>()  // the turn curves' t (..., S)
                                  .Arg<ffi::Buffer<ffi::F32>>()  // cell costs (..., H, W), (..., 0, 0) on binary maps
                                  .Arg<ffi::Buffer<ffi::F32>>()  // cost tolerance (...)
                                  .Attr<int64_t>("mode")         // 0 "segmented", 1 "none"
                                  .Attr<float>("clear_cap")      // < 0: exact clearance
                                  .Ret<ffi::Buffer<ffi::S32>>()  // key nodes (..., P, 2)
                                  .Ret<ffi::Buffer<ffi::S32>>()  // n_nodes (...)
                                  .Ret<ffi::Buffer<ffi::F32>>()  // trajectory points (..., T, 2)
                                  .Ret<ffi::Buffer<ffi::S32>>()  // n_traj (...)
                                  .Ret<ffi::Buffer<ffi::F32>>()  // length (...)
                                  .Ret<ffi::Buffer<ffi::F32>>()  // curvature (..., T)
                                  .Ret<ffi::Buffer<ffi::PRED>>()  // overflow (...)
                                  .Ret<ffi::Buffer<ffi::S32>>());  // turns kept sharp (...)
