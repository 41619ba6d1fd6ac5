// Exact weighted A* on 8-connected grids as an XLA FFI handler (CPU), batched over lanes.
//
// The semantics are those of the JAX search (jaxplan/search/_astar.py), bit for bit:
//   * float32 throughout; g accumulates moves of cost 1 and float32(sqrt 2); the priority is
//     fl(fl(w * g) + fl((1 - w) * h)) (built with -ffp-contract=off, so never an FMA);
//   * the open node with the smallest (priority, h, flat index) is expanded first;
//   * a neighbour is (re)opened only when its new g is strictly smaller; closed nodes are final;
//   * expanded counts nodes moved to the closed list (start and goal included), generated the
//     distinct nodes ever opened (start included), steps the loop iterations (one per
//     expansion, plus the one that finds the open list empty), capped at max_steps;
//   * cost is n_straight + n_diag * float32(sqrt 2) of the returned path rounded once (exact
//     in int64, one int64 -> float32 conversion), or the goal's float32 g on PATH_OVERFLOW.
//   * on cost maps (cost_rule "mean" / "entered"; "none" leaves the cost inputs unread): a move costs len * ((c_a + c_b) * 0.5) (rule
//     "mean") or len * c_b ("entered"), each operation rounded to float32 (jaxplan/grid/_costs.py),
//     the heuristic is multiplied by the lane's h_scale, and cost is the goal's float32 g.
//
// Here the open list is a 4-ary heap of (priority, h, flat) entries, one per open node: the
// heap keeps each node's position, so an improved node's entry is lowered in place
// (priorities never grow when g shrinks, rounding being monotone) and every pop is a node to
// expand. All entries are distinct, so the pop order is the JAX search's exact lexicographic
// minimum whatever the heap's layout. The best new entry of an expansion goes through
// Heap::pushpop (straight back as the next node when it is below the heap's top), the others
// are pushed: on corner-to-corner 64 x 64 queries the heap sees 0.58 pushpops (0.40 of them
// sifting), 0.48 pushes, 0.42 pops and 0.33 lowered entries per expansion
// (docs/benchmarks/2026-12-18-astar-open-list.md). An expansion
// compares the new g with its twelve-cell neighbourhood at once (three rows of four, SSE on
// x86-64) and writes only the cells it improves. Per-cell scratch (g, +inf unseen and -inf
// closed, and the move that reached the cell) belongs to each worker thread and is reused
// across its lanes: a lane resets the cells it opened, so nothing is cleared map-wide.
//
// Batching: every input has the same number R of leading batch axes (the unbatched call
// R = 0); each axis is either the output's size or 1 (broadcast), which is what
// jax.ffi.ffi_call(..., vmap_method="expand_dims") produces under nested vmap. Lanes are
// spread over a small pool of std::threads by an atomic counter. Inputs are checked (ranks, shapes, dtypes:
// an ffi::Error, never a crash) and every lane bounds-checks its start and goal (status
// INVALID_INPUT, as in the JAX search).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#if defined(__SSE2__) && !defined(JAXPLAN_ASTAR_SCALAR)
#include <emmintrin.h>
#endif

#include "jaxplan_layout.h"  // generated from jaxplan/native/layout.py by the build
#include "broadcast.h"
#include "pool.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

// the status codes, the move order and float32(sqrt 2) come from the generated layout
using jaxplan_native::kDc;
using jaxplan_native::kDr;
using jaxplan_native::kInvalidInput;
using jaxplan_native::kNoPath;
using jaxplan_native::kOk;
using jaxplan_native::kOutOfSteps;
using jaxplan_native::kPathOverflow;
using jaxplan_native::kSideCol;
using jaxplan_native::kSideRow;
using jaxplan_native::kSqrt2Numerator;

constexpr float kInf = std::numeric_limits<float>::infinity();

enum class Heuristic { kEuclidean, kManhattan, kChebyshev, kOctile };
// how a move is costed: binary maps (1 or sqrt 2), or on a cost map (jaxplan/grid/_costs.py)
enum class CostRule { kNone, kMean, kEntered };
enum class Diagonal { kNoCornerCutting, kNoSqueeze, kAllow };

// kDr / kDc: grid.OFFSETS (N, E, S, W, NE, SE, SW, NW); kSideRow / kSideCol: for each
// diagonal k (4..7), the straight moves whose cells it passes (row part, col part)

// kLegal[rule][free]: the legal moves (bit k = OFFSETS[k]) of a free cell whose 8 neighbours'
// free bits are `free`, under each diagonal rule (grid.move_mask as a table).
struct LegalTable {
  uint8_t t[3][256];
  constexpr LegalTable() : t{}, t9{} {
    for (int rule = 0; rule < 3; ++rule) {
      for (int f = 0; f < 256; ++f) {
        int out = f & 0x0f;
        for (int k = 4; k < 8; ++k) {
          if (!(f >> k & 1)) continue;
          const bool a = f >> kSideRow[k] & 1, b = f >> kSideCol[k] & 1;
          const bool ok = rule == 0 ? (a && b) : rule == 1 ? (a || b) : true;
          if (ok) out |= 1 << k;
        }
        t[rule][f] = static_cast<uint8_t>(out);
      }
      // the same, indexed by the 3 x 3 block around the cell: bit 3 * (dr + 1) + (dc + 1)
      for (int m = 0; m < 512; ++m) {
        int f = 0;
        for (int k = 0; k < 8; ++k) f |= (m >> (3 * (kDr[k] + 1) + kDc[k] + 1) & 1) << k;
        t9[rule][m] = t[rule][f];
      }
    }
  }
  uint8_t t9[3][512];
};
constexpr LegalTable kLegal;

// The neighbourhood in "spatial" order: position p = 4 * (dr + 1) + (dc + 1) for the cell at
// (dr, dc) from the expanded one (dr, dc in -1..1; positions 3, 5, 7 and 11 are not
// neighbours), so that each of the three rows is four consecutive cells of the padded map.
struct SpatialTable {
  uint16_t legal[3][512];  // kLegal.t9 with bit p for the move to spatial position p
  constexpr SpatialTable() : legal{} {
    int move_at[12] = {};  // the move k with (kDr[k], kDc[k]) = (dr, dc), or -1
    for (int p = 0; p < 12; ++p) move_at[p] = -1;
    for (int k = 0; k < 8; ++k) move_at[4 * (kDr[k] + 1) + kDc[k] + 1] = k;
    for (int rule = 0; rule < 3; ++rule) {
      for (int m = 0; m < 512; ++m) {
        int out = 0;
        for (int p = 0; p < 12; ++p)
          if (move_at[p] >= 0 && (kLegal.t9[rule][m] >> move_at[p] & 1)) out |= 1 << p;
        legal[rule][m] = static_cast<uint16_t>(out);
      }
    }
  }
};
constexpr SpatialTable kSpatial;

// The free flags (bytes 0 / 1) at p[0], p[1], p[2] as bits 0, 1, 2: one unaligned load and a
// multiplication that moves the three low bits of the bytes next to each other (the partial
// products land on distinct bits, so nothing carries into bits 16..18).
inline unsigned ThreeFree(const uint8_t* p) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  uint32_t v;
  std::memcpy(&v, p, sizeof(v));
  return ((v & 0x010101u) * 0x010204u) >> 16 & 7u;
#else
  return static_cast<unsigned>(p[0]) | static_cast<unsigned>(p[1]) << 1 | static_cast<unsigned>(p[2]) << 2;
#endif
}

// An open-list entry, as one 128-bit integer: (priority bits, h bits, padded cell index) from
// the high word down. The priority and h are non-negative floats (w in [0, 1], g, h >= 0,
// never -0.0), so their bit patterns order like their values, and one unsigned comparison
// orders entries by (priority, h, index). The padded index (row + 1) * (W + 2) + col + 1 is
// ordered like the flat index row * W + col (both are row-major), so this is the JAX search's
// (priority, h, flat index) tie-break.
using Entry = unsigned __int128;
// above every entry (a priority's sign bit is 0): the heap's filler past its last entry
constexpr Entry kMaxEntry = ~Entry{0};

inline uint32_t Bits(float x) {
  uint32_t u;
  std::memcpy(&u, &x, sizeof(u));
  return u;
}

inline Entry MakeEntry(float key, float h, int32_t idx) {
  const uint64_t hi = uint64_t{Bits(key)} << 32 | Bits(h);
  return static_cast<Entry>(hi) << 64 | static_cast<uint32_t>(idx);
}

inline int32_t EntryIndex(Entry e) { return static_cast<int32_t>(static_cast<uint64_t>(e)); }

// 4-ary min-heap of entries, at most one per cell; pos[cell] is the slot of the cell's entry
// (kept up to date by every move, valid while the cell is in the heap).
// Four children per node halve the depth of a binary heap; the smallest of the four is found
// with two independent comparisons and one more, without branches. Entry i lives at slot
// i + 3 of a 64-byte aligned buffer, so the four children 4i + 1 .. 4i + 4 of an entry fill
// exactly one cache line (unshifted they straddle two, and a pop reads a line per level).
// Every slot past the last entry holds kMaxEntry, so a node's four child slots can always be
// compared, full group or not (no branch on the group's size), and an empty heap's top is
// above any entry.
struct Heap {
  std::vector<Entry> buf;  // capacity, 4 filler slots past it and slack for the alignment
  Entry* a = nullptr;      // entry 0
  size_t n = 0, cap = 0;

  bool empty() const { return n == 0; }
  void clear() {
    if (a == nullptr) Grow();
    std::fill(a, a + n, kMaxEntry);
    n = 0;
  }

  void Grow() {
    const size_t new_cap = std::max<size_t>(256, 2 * cap);
    std::vector<Entry> nb(new_cap + 16, kMaxEntry);  // entry 0 at most 6 slots in
    const uintptr_t base = (reinterpret_cast<uintptr_t>(nb.data()) + 63) & ~uintptr_t{63};
    Entry* na = reinterpret_cast<Entry*>(base) + 3;
    if (n > 0) std::memcpy(static_cast<void*>(na), a, n * sizeof(Entry));
    buf.swap(nb);
    a = na;
    cap = new_cap;
  }

  int32_t* pos = nullptr;  // per padded cell, the lane's scratch

  void Put(size_t i, Entry e) {
    a[i] = e;
    pos[EntryIndex(e)] = static_cast<int32_t>(i);
  }

  // e moves up from slot i (a hole) to where it belongs
  void SiftUp(size_t i, Entry e) {
    while (i > 0) {
      const size_t p = (i - 1) >> 2;
      if (a[p] <= e) break;
      Put(i, a[p]);
      i = p;
    }
    Put(i, e);
  }

  void push(Entry e) {
    if (n == cap) Grow();
    SiftUp(n++, e);
  }

  // e, no larger than the entry of its cell in the heap, replaces it (its priority fell; h and
  // the index are the cell's)
  void decrease(Entry e) { SiftUp(static_cast<size_t>(pos[EntryIndex(e)]), e); }

  // the index of the smallest child of i (c = 4i + 1 < n; slots past n hold kMaxEntry)
  size_t MinChild(size_t c) const {
    const size_t m01 = c + (a[c + 1] < a[c]);
    const size_t m23 = c + 2 + (a[c + 3] < a[c + 2]);
    return a[m23] < a[m01] ? m23 : m01;
  }

  // the smallest of the heap and e, which replaces it (heapq.heappushpop): e itself when it is
  // below the top (no heap work at all: a search walking on along its best successor), else
  // the top, with e sifted down from the root (one sift instead of a push and a pop)
  Entry pushpop(Entry e) {
    if (e < a[0]) return e;  // an empty heap's a[0] is kMaxEntry
    const Entry top = a[0];
    size_t i = 0;
    for (;;) {
      const size_t c = 4 * i + 1;
      if (c >= n) break;
      const size_t m = MinChild(c);
      if (!(a[m] < e)) break;
      Put(i, a[m]);
      i = m;
    }
    Put(i, e);
    return top;
  }

  // removes and returns the smallest entry (non-empty heap): the hole at the root walks down
  // along the smallest children to a leaf, then the last entry fills it and sifts up (usually
  // a step or two: it came from the bottom). Inlined into the search (with the filler slots,
  // 2-7 % faster than a call on 64 x 64 and random512 maps:
  // docs/benchmarks/2026-12-18-astar-open-list.md)
  __attribute__((always_inline)) Entry pop() {
    const Entry top = a[0];
    const Entry last = a[--n];
    a[n] = kMaxEntry;
    if (n == 0) return top;
    size_t i = 0;
    for (;;) {
      const size_t c = 4 * i + 1;
      if (c >= n) break;
      const size_t m = MinChild(c);
      Put(i, a[m]);
      i = m;
    }
    SiftUp(i, last);
    return top;
  }
};

struct Config {
  int64_t h = 0, w = 0;
  Heuristic heuristic = Heuristic::kEuclidean;
  Diagonal diagonal = Diagonal::kNoCornerCutting;
  int64_t max_steps = 0;
  int64_t max_path = 0;
  bool masks = false;
  float octile_k = 0.0f;  // fl32(fl32(sqrt 2) - 1)
  float sqrt2 = 0.0f;
  CostRule rule = CostRule::kNone;
};

// One lane's inputs and outputs (pointers into the batch buffers).
struct Lane {
  const uint8_t* occ;
  const float* cells;  // (H, W) cell costs on a cost map, else null
  float h_scale;      // the heuristic's factor on a cost map (< 0 or NaN: invalid costs)
  const int32_t* start;
  const int32_t* goal;
  float w;
  bool* found;
  int32_t* status;
  float* cost;
  int32_t* path;  // (max_path, 2)
  int32_t* path_len;
  int32_t* expanded;
  int32_t* generated;
  int32_t* steps;
  bool* closed;  // (H, W) closed / opened masks; null without masks
  bool* opened;
};

// Search state of a cell: its g, +inf while unseen and -inf once closed (so "the new g is
// strictly smaller" is the whole test of a legal move: an unseen cell always improves, a closed
// one never), and the spatial position p (SpatialTable) of the move that last improved it, so
// its parent is cell - d_sp[p].
// A lane leaves only the cells it opened (its `touched` list) to reset, so nothing is cleared
// over the whole map between lanes.
constexpr float kClosedG = -std::numeric_limits<float>::infinity();

// A cell's move as its own byte type: a store through uint8_t* may alias any object (the
// heap's pointers and size included), which made the compiler reload them after every move
// written; a store of an enum may not.
enum class Move : uint8_t {};

// Per-thread scratch, reused across lanes. Cells are indexed on the map padded with a ring of
// obstacles, (H + 2) x (W + 2), so neighbour look-ups need no bounds checks.
struct Scratch {
  std::vector<uint8_t> free;  // padded: 1 = free cell of the current map
  std::vector<float> g;       // padded, and one more: a row of four reads one cell past the last
  std::vector<float> cost;    // padded like g, +inf on the ring: the cell costs of a cost map
  std::vector<Move> move;  // padded
  std::vector<int32_t> touched;  // the cells the current lane opened
  std::vector<int32_t> pos;      // padded: the heap slot of an open cell's entry
  Heap heap;
  std::vector<int32_t> rev;
  const uint8_t* map = nullptr;  // the map `free` was built from (shared maps are built once)
  const float* cost_map = nullptr;  // the costs `cost` was built from
  int64_t h = -1, w = -1;        // the map shape the buffers are laid out for

  void Prepare(const Config& cfg, const uint8_t* occ, const float* costs) {
    const int64_t pw = cfg.w + 2, pn = (cfg.h + 2) * pw;
    // laid out anew for every other shape, also one with as many padded cells (6 x 1 after
    // 1 x 6): `free` keeps its padding ring only for the shape it was built for
    if (cfg.h != h || cfg.w != w) {
      h = cfg.h;
      w = cfg.w;
      free.assign(pn + 4, 0);  // ThreeFree reads a byte past the last padded cell
      g.assign(pn + 1, kInf);
      move.assign(pn, Move{});
      pos.assign(pn, 0);
      touched.resize(cfg.h * cfg.w);
      map = nullptr;
      cost.clear();
      cost_map = nullptr;
    }
    if (static_cast<int64_t>(rev.size()) < cfg.max_path) rev.resize(cfg.max_path);
    heap.clear();
    heap.pos = pos.data();
    if (occ != map) {
      for (int64_t r = 0; r < cfg.h; ++r) FreeRow(occ + r * cfg.w, free.data() + (r + 1) * pw + 1, cfg.w);
      map = occ;
    }
    if (costs != nullptr && costs != cost_map) {
      if (cost.empty()) cost.assign(pn + 1, kInf);
      for (int64_t r = 0; r < cfg.h; ++r) {
        std::memcpy(cost.data() + (r + 1) * pw + 1, costs + r * cfg.w, static_cast<size_t>(cfg.w) * sizeof(float));
      }
      cost_map = costs;
    }
  }

  // every cell unseen again: only the ones a lane opened changed
  void Reset(int64_t n_touched) {
    float* gp = g.data();
    for (int64_t i = 0; i < n_touched; ++i) gp[touched[i]] = kInf;
  }

  // one padded row of free flags from a map row, eight bytes at a time (at -O2 the byte loop
  // is not vectorised, and on 20 x 20 maps, one per lane, it cost a few % of the search):
  // per byte, bit 7 of (b & 0x7f) + 0x7f, or b, is set exactly when b != 0
  static void FreeRow(const uint8_t* __restrict row, uint8_t* __restrict out, int64_t n) {
    constexpr uint64_t kLow7 = 0x7f7f7f7f7f7f7f7fULL, kOnes = 0x0101010101010101ULL;
    int64_t c = 0;
    for (; c + 8 <= n; c += 8) {
      uint64_t v;
      std::memcpy(&v, row + c, sizeof(v));
      const uint64_t nonzero = (((v & kLow7) + kLow7) | v) >> 7 & kOnes;
      const uint64_t f = nonzero ^ kOnes;
      std::memcpy(out + c, &f, sizeof(f));
    }
    for (; c < n; ++c) out[c] = row[c] == 0;
  }
};

inline float Priority(float w, float one_minus_w, float g, float h) {
  const float a = w * g;
  const float b = one_minus_w * h;
  return a + b;
}

// float32 of n_straight + n_diag * float32(sqrt 2), rounded once (count_cost of jaxplan/search/_common.py)
inline float CountCost(int64_t n_straight, int64_t n_diag) {
  const int64_t m = n_straight * (int64_t{1} << 23) + n_diag * kSqrt2Numerator;
  return static_cast<float>(m) * 0x1p-23f;
}

// grid.heuristic_value from the absolute row and column differences as floats (exact integers)
template <Heuristic kHeur>
inline float HeuristicOfDiff(float dr, float dc, float octile_k) {
  if constexpr (kHeur == Heuristic::kEuclidean) {
    return std::sqrt(dr * dr + dc * dc);
  } else if constexpr (kHeur == Heuristic::kManhattan) {
    return dr + dc;
  } else if constexpr (kHeur == Heuristic::kChebyshev) {
    return std::max(dr, dc);
  } else {
    const float k_lo = octile_k * std::min(dr, dc);  // rounded to float32 (no contraction)
    return std::max(dr, dc) + k_lo;
  }
}

// n / d for 0 <= n < 2**31 and 1 <= d < 2**31 by one multiplication (Granlund-Montgomery:
// m = ceil(2**(32 + l) / d) with l = ceil(log2 d) is exact for every n below 2**32; n * m
// stays below 2**64). A hardware division costs tens of cycles on every expansion.
struct RowDivider {
  uint64_t m;
  int shift;
  explicit RowDivider(int32_t d) {
    int l = 0;
    while ((int64_t{1} << l) < d) ++l;
    shift = 32 + l;
    m = ((uint64_t{1} << shift) + static_cast<uint64_t>(d) - 1) / static_cast<uint64_t>(d);
  }
  int32_t Row(int32_t n) const { return static_cast<int32_t>((static_cast<uint64_t>(n) * m) >> shift); }
};

// The cost of the move to spatial position p (len = 1 or float32 sqrt 2) on a cost map: the
// float32 operations of jaxplan.grid.edge_costs, in its order (no contraction in this build)
template <CostRule kRule>
inline float EdgeCost(float len, float c_from, float c_to) {
  if constexpr (kRule == CostRule::kMean) {
    return len * ((c_from + c_to) * 0.5f);
  } else {
    return len * c_to;
  }
}

// Which of the twelve cells of the three rows of four around `cur` (spatial order, see
// SpatialTable) a move from `cur` would improve: bit p of *lower is set where g_cur + the move's
// cost (1 or float32 sqrt 2; on a cost map times the rule's cell cost, EdgeCost, with `cost`
// padded like g with +inf) < g of that cell, bit p of *unseen where the cell is unseen.
// The four cells of a row are compared at once where the CPU has SSE (every x86-64); the
// float32 additions and comparisons are the same IEEE operations either way. Bits of
// positions that are not moves are garbage: the legal mask clears them. (-DJAXPLAN_ASTAR_SCALAR
// builds the scalar form on x86-64 too, to check that both search alike.)
template <CostRule kRule>
inline void LowerMasks(const float* g, const float* cost, int32_t cur, int32_t pw, float g_cur, float sqrt2,
                       unsigned* lower, unsigned* unseen) {
#if defined(__SSE2__) && !defined(JAXPLAN_ASTAR_SCALAR)
  const __m128 base = _mm_set1_ps(g_cur);
  // g_cur + the moves' costs to the row of four cells from cur + off (binary maps: `cost` is
  // null and never offset)
  const auto g_new = [&](__m128 len, int32_t off) {
    if constexpr (kRule == CostRule::kNone) {
      (void)off;
      return _mm_add_ps(base, len);
    } else {
      const __m128 to = _mm_loadu_ps(cost + cur + off);
      const __m128 per_len =
          kRule == CostRule::kMean ? _mm_mul_ps(_mm_add_ps(_mm_set1_ps(cost[cur]), to), _mm_set1_ps(0.5f)) : to;
      return _mm_add_ps(base, _mm_mul_ps(len, per_len));
    }
  };
  const __m128 len_edge = _mm_setr_ps(sqrt2, 1.0f, sqrt2, 0.0f);  // rows above and below
  const __m128 len_mid = _mm_setr_ps(1.0f, 0.0f, 1.0f, 0.0f);
  const __m128 inf = _mm_set1_ps(kInf);
  const __m128 up = _mm_loadu_ps(g + cur - pw - 1);
  const __m128 row = _mm_loadu_ps(g + cur - 1);
  const __m128 down = _mm_loadu_ps(g + cur + pw - 1);
  *lower = static_cast<unsigned>(_mm_movemask_ps(_mm_cmplt_ps(g_new(len_edge, -pw - 1), up)) |
                                 _mm_movemask_ps(_mm_cmplt_ps(g_new(len_mid, -1), row)) << 4 |
                                 _mm_movemask_ps(_mm_cmplt_ps(g_new(len_edge, pw - 1), down)) << 8);
  *unseen = static_cast<unsigned>(_mm_movemask_ps(_mm_cmpeq_ps(up, inf)) |
                                  _mm_movemask_ps(_mm_cmpeq_ps(row, inf)) << 4 |
                                  _mm_movemask_ps(_mm_cmpeq_ps(down, inf)) << 8);
#else
  unsigned lo = 0, un = 0;
  for (int r = 0; r < 3; ++r) {
    const float* q = g + cur + (r - 1) * pw - 1;
    for (int c = 0; c < 4; ++c) {
      const bool diag = r != 1 && c != 1;
      const float len = diag ? sqrt2 : 1.0f;
      float g_new;
      if constexpr (kRule == CostRule::kNone) {
        g_new = g_cur + len;
      } else {
        g_new = g_cur + EdgeCost<kRule>(len, cost[cur], cost[cur + (r - 1) * pw - 1 + c]);
      }
      lo |= static_cast<unsigned>(g_new < q[c]) << (4 * r + c);
      un |= static_cast<unsigned>(q[c] == kInf) << (4 * r + c);
    }
  }
  *lower = lo;
  *unseen = un;
#endif
}

// The closed (g = -inf) and opened (g != +inf) masks of a lane. A search that opened more than
// an eighth of the map is read off g row by row (sixteen cells at a time on x86-64); a smaller
// one clears the masks and marks the cells it opened.
inline void WriteMasks(const float* g, int64_t H, int64_t W, const int32_t* touched, int64_t n_touched,
                       const RowDivider& div, bool* closed, bool* opened) {
  const int64_t PW = W + 2;
  if (8 * n_touched < H * W) {
    std::memset(closed, 0, static_cast<size_t>(H * W));
    std::memset(opened, 0, static_cast<size_t>(H * W));
    for (int64_t i = 0; i < n_touched; ++i) {
      const int32_t t = touched[i];
      const int32_t r = div.Row(t);
      const int64_t f = (r - 1) * W + (t - r * PW - 1);
      opened[f] = true;
      closed[f] = g[t] == kClosedG;
    }
    return;
  }
  for (int64_t r = 0; r < H; ++r) {
    const float* row = g + (r + 1) * PW + 1;
    bool* c_out = closed + r * W;
    bool* o_out = opened + r * W;
    int64_t c = 0;
#if defined(__SSE2__) && !defined(JAXPLAN_ASTAR_SCALAR)
    const __m128 neg_inf = _mm_set1_ps(kClosedG), inf = _mm_set1_ps(kInf);
    const __m128i one = _mm_set1_epi8(1);
    for (; c + 16 <= W; c += 16) {
      __m128 v[4];
      for (int q = 0; q < 4; ++q) v[q] = _mm_loadu_ps(row + c + 4 * q);
      // all-ones / zero lanes, packed to bytes (signed saturation keeps -1 and 0), then 1 / 0
      const auto pack = [&](__m128 m0, __m128 m1, __m128 m2, __m128 m3) {
        const __m128i lo = _mm_packs_epi32(_mm_castps_si128(m0), _mm_castps_si128(m1));
        const __m128i hi = _mm_packs_epi32(_mm_castps_si128(m2), _mm_castps_si128(m3));
        return _mm_and_si128(_mm_packs_epi16(lo, hi), one);
      };
      _mm_storeu_si128(reinterpret_cast<__m128i*>(c_out + c),
                       pack(_mm_cmpeq_ps(v[0], neg_inf), _mm_cmpeq_ps(v[1], neg_inf), _mm_cmpeq_ps(v[2], neg_inf),
                            _mm_cmpeq_ps(v[3], neg_inf)));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(o_out + c),
                       pack(_mm_cmpneq_ps(v[0], inf), _mm_cmpneq_ps(v[1], inf), _mm_cmpneq_ps(v[2], inf),
                            _mm_cmpneq_ps(v[3], inf)));
    }
#endif
    for (; c < W; ++c) {
      c_out[c] = row[c] == kClosedG;
      o_out[c] = row[c] != kInf;
    }
  }
}

template <Heuristic kHeur, CostRule kRule>
void Search(const Config& cfg, const Lane& ln, Scratch& s) {
  constexpr bool kWeighted = kRule != CostRule::kNone;
  const int64_t H = cfg.h, W = cfg.w, P = cfg.max_path;
  const int64_t PW = W + 2;
  const int64_t sr = ln.start[0], sc = ln.start[1], gr = ln.goal[0], gc = ln.goal[1];
  const float w = ln.w;
  s.Prepare(cfg, ln.occ, kWeighted ? ln.cells : nullptr);
  const uint8_t* fr = s.free.data();
  const float* cp = kWeighted ? s.cost.data() : nullptr;
  const float h_scale = ln.h_scale;
  // the heuristic of a cell from its |row| and |col| differences (exact small integers)
  const auto heuristic = [&](int32_t dr, int32_t dc) {
    const float h = HeuristicOfDiff<kHeur>(static_cast<float>(dr), static_cast<float>(dc), cfg.octile_k);
    if constexpr (kWeighted) {
      return h * h_scale;
    } else {
      return h;
    }
  };
  float* g = s.g.data();
  Move* mv = s.move.data();
  int32_t* touched = s.touched.data();
  Heap& heap = s.heap;
  const float one_minus_w = 1.0f - w;
  const float sqrt2 = cfg.sqrt2;
  const int32_t pw32 = static_cast<int32_t>(PW);
  const int32_t gr32 = static_cast<int32_t>(gr), gc32 = static_cast<int32_t>(gc);
  const int32_t s_pad = static_cast<int32_t>((sr + 1) * PW + sc + 1);
  const int32_t g_pad = static_cast<int32_t>((gr + 1) * PW + gc + 1);
  // per spatial position p (SpatialTable): the padded index step and the move's cost
  int32_t d_sp[12];
  float cost_sp[12];
  for (int p = 0; p < 12; ++p) {
    const int r = (p >> 2) - 1, c = (p & 3) - 1;
    d_sp[p] = static_cast<int32_t>(r * PW + c);
    cost_sp[p] = (r != 0 && c != 0) ? sqrt2 : 1.0f;
  }
  const uint16_t* legal9 = kSpatial.legal[static_cast<int>(cfg.diagonal)];

  g[s_pad] = 0.0f;
  touched[0] = s_pad;
  int64_t n_touched = 1;
  // the cells this lane opened are unseen again however the search ends (an exception from
  // the heap's growth included: the thread's scratch serves its later lanes and calls)
  const struct ResetOnExit {
    Scratch& s;
    const int64_t& n;
    ~ResetOnExit() { s.Reset(n); }
  } reset_on_exit{s, n_touched};
  // `held`: an entry that is not in the heap and is no larger than any entry in it (the start,
  // then the successor Heap::pushpop kept), taken before the heap is popped
  Entry held;
  bool have_held = true;
  {
    // |differences| are exact small integers in float32 (maps are far below 2**24 cells a side)
    const float h0 = heuristic(std::abs(static_cast<int32_t>(sr) - gr32), std::abs(static_cast<int32_t>(sc) - gc32));
    held = MakeEntry(Priority(w, one_minus_w, 0.0f, h0), h0, s_pad);
  }
  const RowDivider div(pw32);
  int64_t steps = 0;
  bool found = false, empty = false;
  float g_goal = kInf;
  const int64_t cap = cfg.max_steps;
  while (steps < cap) {
    ++steps;
    int32_t cur = -1;
    if (have_held) {  // the smallest open node: every entry is one (no stale duplicates)
      cur = EntryIndex(held);
      have_held = false;
    } else if (!heap.empty()) {
      cur = EntryIndex(heap.pop());
    }
    if (cur < 0) {
      empty = true;
      break;
    }
    const float g_cur = g[cur];
    if (cur == g_pad) {
      g[cur] = kClosedG;
      found = true;
      g_goal = g_cur;
      break;
    }
    const unsigned block = ThreeFree(fr + cur - pw32 - 1) | ThreeFree(fr + cur - 1) << 3 |
                           ThreeFree(fr + cur + pw32 - 1) << 6;
    // the legal moves that improve their cell (an unseen cell always does, a closed one never;
    // typically two of eight): only these are written and get an entry
    unsigned lower, unseen;
    LowerMasks<kRule>(g, cp, cur, pw32, g_cur, sqrt2, &lower, &unseen);
    // closed only now: the middle row's 16-byte load covers g[cur], and a load wider than a
    // store still in flight cannot take its value from it; it waits for the store to reach
    // the cache (7-10 % faster on 20 x 20 and 64 x 64 maps in this order:
    // docs/benchmarks/2026-12-18-astar-open-list.md)
    g[cur] = kClosedG;
    unsigned improved = legal9[block] & lower;
    if (improved == 0) continue;
    const int32_t pr = div.Row(cur);
    // cell - goal, less one: a neighbour at spatial position p is (dr + p / 4, dc + p % 4) away
    const int32_t dr = pr - 2 - gr32, dc = cur - pr * pw32 - 2 - gc32;
    // a cell reached by the move at spatial position p: its g and move written, its entry made
    const auto improve = [&](int p) {
      const int32_t idx = cur + d_sp[p];
      float g_new;
      if constexpr (kWeighted) {
        g_new = g_cur + EdgeCost<kRule>(cost_sp[p], cp[cur], cp[idx]);
      } else {
        g_new = g_cur + cost_sp[p];
      }
      g[idx] = g_new;
      mv[idx] = static_cast<Move>(p);
      const float hn = heuristic(std::abs(dr + (p >> 2)), std::abs(dc + (p & 3)));
      return MakeEntry(Priority(w, one_minus_w, g_new, hn), hn, idx);
    };
    // open cells reached more cheaply: their entries are lowered where they are in the heap
    for (unsigned again = improved & ~unseen; again != 0; again &= again - 1) {
      heap.decrease(improve(__builtin_ctz(again)));
    }
    // the new cells' entries: the smallest goes through pushpop (straight back as the next
    // cell when it is below the heap's top), the others are pushed. The minimum is kept while the entries are made (the
    // larger of each comparison goes to `rest`): one loop instead of three (make, find the
    // minimum, push the others), so fewer loop exits to mispredict
    // (docs/benchmarks/2026-12-17-astar-lanes.md)
    unsigned fresh = improved & unseen;
    if (fresh == 0) continue;
    const auto next_entry = [&]() {
      const Entry e = improve(__builtin_ctz(fresh));
      fresh &= fresh - 1;
      touched[n_touched++] = EntryIndex(e);
      return e;
    };
    Entry best = next_entry();
    Entry rest[7];
    int n_rest = 0;
    while (fresh) {
      const Entry e = next_entry();
      const bool lower_entry = e < best;
      rest[n_rest++] = lower_entry ? best : e;
      best = lower_entry ? e : best;
    }
    for (int i = 0; i < n_rest; ++i) heap.push(rest[i]);
    held = heap.pushpop(best);
    have_held = true;
  }

  *ln.expanded = static_cast<int32_t>(empty ? steps - 1 : steps);  // every other step expanded a node
  *ln.generated = static_cast<int32_t>(n_touched);
  *ln.steps = static_cast<int32_t>(steps);
  *ln.found = found;
  if (ln.closed != nullptr) WriteMasks(g, H, W, touched, n_touched, div, ln.closed, ln.opened);
  if (!found) {
    *ln.status = empty ? kNoPath : kOutOfSteps;
    return;
  }
  // read the path back from the goal, at most max_path cells (the ones nearest the goal)
  int32_t* rev = s.rev.data();
  int64_t n_cells = 0;
  int64_t node = g_pad;
  const int64_t PN = (H + 2) * PW;
  while (node >= 0 && n_cells < P) {
    rev[n_cells++] = static_cast<int32_t>(node);
    if (node == s_pad) {
      node = -1;
    } else {
      const int64_t p = node - d_sp[static_cast<int>(mv[node])];
      // defensive: a chain leaving this lane's seen cells ends the path (cannot happen)
      node = (p >= 0 && p < PN && g[p] != kInf) ? p : -1;
    }
  }
  const bool overflow = node >= 0;
  int64_t n_straight = 0, n_diag = 0;
  for (int64_t j = 0; j < n_cells; ++j) {
    const int32_t f = rev[n_cells - 1 - j];
    ln.path[2 * j] = static_cast<int32_t>(f / PW - 1);
    ln.path[2 * j + 1] = static_cast<int32_t>(f % PW - 1);
    if (j > 0) {
      const bool dr = ln.path[2 * j] != ln.path[2 * j - 2];
      const bool dc = ln.path[2 * j + 1] != ln.path[2 * j - 1];
      if (dr && dc) ++n_diag;
      else if (dr || dc) ++n_straight;
    }
  }
  *ln.path_len = static_cast<int32_t>(n_cells);
  *ln.status = overflow ? kPathOverflow : kOk;
  *ln.cost = overflow || kWeighted ? g_goal : CountCost(n_straight, n_diag);
}

template <CostRule kRule>
void SearchWith(const Config& cfg, const Lane& ln, Scratch& s) {
  switch (cfg.heuristic) {
    case Heuristic::kEuclidean:
      return Search<Heuristic::kEuclidean, kRule>(cfg, ln, s);
    case Heuristic::kManhattan:
      return Search<Heuristic::kManhattan, kRule>(cfg, ln, s);
    case Heuristic::kChebyshev:
      return Search<Heuristic::kChebyshev, kRule>(cfg, ln, s);
    case Heuristic::kOctile:
      return Search<Heuristic::kOctile, kRule>(cfg, ln, s);
  }
}

// Kept a function of its own: inlined into the thread pool's lambda (with the lane's set-up
// and the scratch look-up) the search ran about 7 % slower in the batched call
// (docs/benchmarks/2026-12-18-astar-open-list.md).
__attribute__((noinline)) void SolveLane(const Config& cfg, const Lane& ln, Scratch& s) {
  const int64_t H = cfg.h, W = cfg.w, N = H * W, P = cfg.max_path;
  // defaults: an invalid / unsolved lane
  *ln.found = false;
  *ln.cost = kInf;
  *ln.path_len = 0;
  *ln.expanded = 0;
  *ln.generated = 0;
  *ln.steps = 0;
  std::fill(ln.path, ln.path + 2 * P, -1);
  const int64_t sr = ln.start[0], sc = ln.start[1], gr = ln.goal[0], gc = ln.goal[1];
  const auto inside = [&](int64_t r, int64_t c) { return r >= 0 && r < H && c >= 0 && c < W; };
  const float w = ln.w;
  const bool valid = inside(sr, sc) && inside(gr, gc) && ln.occ[sr * W + sc] == 0 &&
                     ln.occ[gr * W + gc] == 0 && w >= 0.0f && w <= 1.0f &&  // false for NaN
                     (ln.cells == nullptr || ln.h_scale >= 0.0f);  // a cost map's costs checked
  if (!valid) {
    *ln.status = kInvalidInput;
    if (ln.closed != nullptr) {
      std::memset(ln.closed, 0, static_cast<size_t>(N));
      std::memset(ln.opened, 0, static_cast<size_t>(N));
    }
    return;
  }
  switch (cfg.rule) {
    case CostRule::kNone:
      return SearchWith<CostRule::kNone>(cfg, ln, s);
    case CostRule::kMean:
      return SearchWith<CostRule::kMean>(cfg, ln, s);
    case CostRule::kEntered:
      return SearchWith<CostRule::kEntered>(cfg, ln, s);
  }
}

using jaxplan_native::Broadcast;
using jaxplan_native::Offset;

ffi::Error AStarImpl(ffi::AnyBuffer occ, ffi::Buffer<ffi::S32> start, ffi::Buffer<ffi::S32> goal,
                     ffi::Buffer<ffi::F32> w, ffi::Buffer<ffi::F32> cells, ffi::Buffer<ffi::F32> h_scale,
                     std::string_view heuristic, std::string_view diagonal, std::string_view cost_rule,
                     int64_t max_steps, int64_t max_path, ffi::ResultBuffer<ffi::PRED> found,
                     ffi::ResultBuffer<ffi::S32> status, ffi::ResultBuffer<ffi::F32> cost,
                     ffi::ResultBuffer<ffi::S32> path, ffi::ResultBuffer<ffi::S32> path_len,
                     ffi::ResultBuffer<ffi::S32> expanded, ffi::ResultBuffer<ffi::S32> generated,
                     ffi::ResultBuffer<ffi::S32> steps, ffi::ResultBuffer<ffi::PRED> closed,
                     ffi::ResultBuffer<ffi::PRED> opened) {
  Config cfg;
  // "none": a binary map (the cost inputs are not read); "mean" / "entered": a cost map
  if (cost_rule == "none") cfg.rule = CostRule::kNone;
  else if (cost_rule == "mean") cfg.rule = CostRule::kMean;
  else if (cost_rule == "entered") cfg.rule = CostRule::kEntered;
  else return ffi::Error::InvalidArgument("jaxplan native astar: unknown cost rule " + std::string(cost_rule));
  const bool weighted = cfg.rule != CostRule::kNone;
  if (heuristic == "euclidean") cfg.heuristic = Heuristic::kEuclidean;
  else if (heuristic == "manhattan") cfg.heuristic = Heuristic::kManhattan;
  else if (heuristic == "chebyshev") cfg.heuristic = Heuristic::kChebyshev;
  else if (heuristic == "octile") cfg.heuristic = Heuristic::kOctile;
  else return ffi::Error::InvalidArgument("jaxplan native astar: unknown heuristic " + std::string(heuristic));
  if (diagonal == "no_corner_cutting") cfg.diagonal = Diagonal::kNoCornerCutting;
  else if (diagonal == "no_squeeze") cfg.diagonal = Diagonal::kNoSqueeze;
  else if (diagonal == "allow") cfg.diagonal = Diagonal::kAllow;
  else return ffi::Error::InvalidArgument("jaxplan native astar: unknown diagonal rule " + std::string(diagonal));
  if (occ.element_type() != ffi::DataType::PRED && occ.element_type() != ffi::DataType::U8) {
    return ffi::Error::InvalidArgument("jaxplan native astar: occ must be bool or uint8");
  }
  if (max_path < 1) return ffi::Error::InvalidArgument("jaxplan native astar: max_path must be >= 1");

  // the batch shape is that of the scalar outputs; every input has the same leading rank
  const auto bdims = found->dimensions();
  const std::vector<int64_t> batch(bdims.begin(), bdims.end());
  const size_t r = batch.size();
  const auto odims = occ.dimensions();
  if (odims.size() != r + 2) return ffi::Error::InvalidArgument("jaxplan native astar: occ rank mismatch");
  cfg.h = odims[r];
  cfg.w = odims[r + 1];
  const int64_t n_cells = cfg.h * cfg.w;
  if (cfg.h < 1 || cfg.w < 1) return ffi::Error::InvalidArgument("jaxplan native astar: empty map");
  // the search indexes the map padded by one ring of cells with int32
  if ((cfg.h + 2) * (cfg.w + 2) >= (int64_t{1} << 31) - 1 || cfg.h >= (int64_t{1} << 24) || cfg.w >= (int64_t{1} << 24)) {
    return ffi::Error::InvalidArgument("jaxplan native astar: map too large for int32 flat indices");
  }
  if (max_path - 1 > (int64_t{1} << 22)) {
    return ffi::Error::InvalidArgument("jaxplan native astar: max_path above 2**22 + 1 is not supported");
  }
  cfg.max_steps = max_steps < 0 ? n_cells : max_steps;
  cfg.max_path = max_path;
  cfg.sqrt2 = static_cast<float>(std::sqrt(2.0));
  cfg.octile_k = cfg.sqrt2 - 1.0f;

  Broadcast b_occ, b_start, b_goal, b_w;
  const std::vector<int64_t> none, two{2}, map{cfg.h, cfg.w}, pth{max_path, 2};
  ffi::Error e = jaxplan_native::MakeBroadcast("astar", "occ", odims, r + 2, batch, map, &b_occ);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast("astar", "start", start.dimensions(), r + 1, batch, two, &b_start);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast("astar", "goal", goal.dimensions(), r + 1, batch, two, &b_goal);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast("astar", "w", w.dimensions(), r, batch, none, &b_w);
  if (e.failure()) return e;
  Broadcast b_cost, b_scale;
  if (weighted) {
    e = jaxplan_native::MakeBroadcast("astar", "cost", cells.dimensions(), r + 2, batch, map, &b_cost);
    if (e.failure()) return e;
    e = jaxplan_native::MakeBroadcast("astar", "h_scale", h_scale.dimensions(), r, batch, none, &b_scale);
    if (e.failure()) return e;
  }
  // outputs must have exactly the batch shape (no broadcasting)
  const int64_t lanes = jaxplan_native::Lanes(batch);
  const auto exact = [&](std::string_view name, ffi::AnyBuffer::Dimensions dims, const std::vector<int64_t>& tr) {
    if (dims.size() != r + tr.size()) return false;
    for (size_t i = 0; i < r; ++i)
      if (dims[i] != batch[i]) return false;
    for (size_t i = 0; i < tr.size(); ++i)
      if (dims[r + i] != tr[i]) return false;
    (void)name;
    return true;
  };
  if (!exact("status", status->dimensions(), none) || !exact("cost", cost->dimensions(), none) ||
      !exact("path", path->dimensions(), pth) || !exact("path_len", path_len->dimensions(), none) ||
      !exact("expanded", expanded->dimensions(), none) || !exact("generated", generated->dimensions(), none) ||
      !exact("steps", steps->dimensions(), none)) {
    return ffi::Error::InvalidArgument("jaxplan native astar: output shapes do not match the batch");
  }
  // the closed / opened masks are (batch..., H, W) each, or both empty without masks
  const size_t mask_count = closed->element_count();
  if (mask_count == static_cast<size_t>(lanes * n_cells) && exact("closed", closed->dimensions(), map) &&
      exact("opened", opened->dimensions(), map)) {
    cfg.masks = true;
  } else if (mask_count == 0 && opened->element_count() == 0) {
    cfg.masks = false;
  } else {
    return ffi::Error::InvalidArgument("jaxplan native astar: the masks must be (batch..., H, W) or empty");
  }
  if (lanes == 0) return ffi::Error::Success();

  const uint8_t* occ_data = static_cast<const uint8_t*>(occ.untyped_data());  // bool is one byte
  const int32_t* start_data = start.typed_data();
  const int32_t* goal_data = goal.typed_data();
  const float* w_data = w.typed_data();
  const float* cost_data = weighted ? cells.typed_data() : nullptr;
  const float* scale_data = weighted ? h_scale.typed_data() : nullptr;
  const auto lane_at = [&](int64_t i) {
    Lane ln;
    ln.occ = occ_data + Offset(b_occ, batch, i);
    ln.cells = cost_data != nullptr ? cost_data + Offset(b_cost, batch, i) : nullptr;
    ln.h_scale = scale_data != nullptr ? scale_data[Offset(b_scale, batch, i)] : 1.0f;
    ln.start = start_data + Offset(b_start, batch, i);
    ln.goal = goal_data + Offset(b_goal, batch, i);
    ln.w = w_data[Offset(b_w, batch, i)];
    ln.found = found->typed_data() + i;
    ln.status = status->typed_data() + i;
    ln.cost = cost->typed_data() + i;
    ln.path = path->typed_data() + i * 2 * max_path;
    ln.path_len = path_len->typed_data() + i;
    ln.expanded = expanded->typed_data() + i;
    ln.generated = generated->typed_data() + i;
    ln.steps = steps->typed_data() + i;
    ln.closed = cfg.masks ? closed->typed_data() + i * n_cells : nullptr;
    ln.opened = cfg.masks ? opened->typed_data() + i * n_cells : nullptr;
    return ln;
  };

  // lanes are claimed in small blocks; the blocks shrink with the map (fewer, longer lanes)
  const int64_t grain = std::max<int64_t>(1, std::min<int64_t>(64, 4096 / n_cells));
  const uint64_t call = jaxplan_native::NextJobId();
  const std::string err = jaxplan_native::RunLanes(
      "astar", lanes, grain, jaxplan_native::NumThreads(lanes, lanes * n_cells), [&, call](int64_t i) {
        // per-thread scratch, kept across calls (its buffers are reused when the map size repeats)
        Scratch& scratch = jaxplan_native::ThreadScratch<Scratch>();
        thread_local uint64_t last_call = 0;
        if (last_call != call) {
          scratch.map = nullptr;  // a new call may reuse the address of an earlier call's map
          scratch.cost_map = nullptr;
          last_call = call;
        }
        SolveLane(cfg, lane_at(i), scratch);
      });
  if (!err.empty()) return ffi::Error(ffi::ErrorCode::kResourceExhausted, err);
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxplanAStar, AStarImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::AnyBuffer>()               // occ (..., H, W) bool / uint8
                                  .Arg<ffi::Buffer<ffi::S32>>()        // start (..., 2)
                                  .Arg<ffi::Buffer<ffi::S32>>()        // goal (..., 2)
                                  .Arg<ffi::Buffer<ffi::F32>>()        // w (...)
                                  .Arg<ffi::Buffer<ffi::F32>>()        // cost (..., H, W); unread when binary
                                  .Arg<ffi::Buffer<ffi::F32>>()        // h_scale (...), < 0: invalid costs
                                  .Attr<std::string_view>("heuristic")
                                  .Attr<std::string_view>("diagonal")
                                  .Attr<std::string_view>("cost_rule")  // "none", "mean", "entered"
                                  .Attr<int64_t>("max_steps")          // < 0: H * W
                                  .Attr<int64_t>("max_path")
                                  .Ret<ffi::Buffer<ffi::PRED>>()       // found (...)
                                  .Ret<ffi::Buffer<ffi::S32>>()        // status
                                  .Ret<ffi::Buffer<ffi::F32>>()        // cost
                                  .Ret<ffi::Buffer<ffi::S32>>()        // path (..., P, 2)
                                  .Ret<ffi::Buffer<ffi::S32>>()        // path_len
                                  .Ret<ffi::Buffer<ffi::S32>>()        // expanded
                                  .Ret<ffi::Buffer<ffi::S32>>()        // generated
                                  .Ret<ffi::Buffer<ffi::S32>>()        // steps
                                  .Ret<ffi::Buffer<ffi::PRED>>()       // closed (..., H, W) or empty
                                  .Ret<ffi::Buffer<ffi::PRED>>());     // opened (..., H, W) or empty

