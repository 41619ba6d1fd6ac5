// One thread, no Python: the native A* kernel's lanes timed on a query set written by
// `python sweeps/astar_expansion_bench.py --dump DIR` (docs/benchmarks/2026-12-17-astar-expansion.md).
//
// The kernel source is included whole (its lane solver lives in an anonymous namespace), so two
// versions of it build into two programs that run interleaved on the same queries; the
// checksum of every lane's cost bits, counts and path shows that they searched alike:
//
//   INC="-I$(python -c 'import jax.ffi; print(jax.ffi.include_dir())') -Ibuild/editable/generated -Ijaxplan/native"
//   g++ -std=c++17 -O2 -ffp-contract=off $INC -DASTAR_SRC='"../jaxplan/native/astar.cc"' \
//       sweeps/astar_kernel_timing.cc -o build/astar_timing
//   build/astar_timing runs/astar/corner64.bin 5     # best of 5 passes over all queries
//
// (ASTAR_SRC is found relative to this file; `git show main:jaxplan/native/astar.cc >
// build/astar_main.cc` and "../build/astar_main.cc" build the other version.)
//
// Octile, w = 0.5, no corner cutting, max_path and max_steps as plan_batch sets them. A third
// argument "mean" or "entered" searches a cost map of that rule instead (cell k of every map
// costs 1 + (k * 2654435761 mod 2**32) / 2**16 mod 100, heuristic factor 1).

#include ASTAR_SRC

#include <chrono>
#include <cstdio>
#include <fstream>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s QUERIES.bin [passes] [none|mean|entered]\n", argv[0]);
    return 2;
  }
  std::ifstream f(argv[1], std::ios::binary);
  const int passes = argc > 2 ? std::atoi(argv[2]) : 3;
  int64_t hdr[4];  // maps (1: shared), H, W, queries
  f.read(reinterpret_cast<char*>(hdr), sizeof hdr);
  const int64_t m = hdr[0], h = hdr[1], w = hdr[2], q = hdr[3];
  std::vector<uint8_t> occ(m * h * w);
  std::vector<int32_t> s(2 * q), g(2 * q);
  f.read(reinterpret_cast<char*>(occ.data()), static_cast<std::streamsize>(occ.size()));
  f.read(reinterpret_cast<char*>(s.data()), 8 * q);
  f.read(reinterpret_cast<char*>(g.data()), 8 * q);
  if (!f) {
    std::fprintf(stderr, "%s: truncated\n", argv[1]);
    return 2;
  }
  Config cfg;
  cfg.h = h;
  cfg.w = w;
  cfg.heuristic = Heuristic::kOctile;
  cfg.diagonal = Diagonal::kNoCornerCutting;
  cfg.max_steps = h * w;
  cfg.max_path = std::min<int64_t>(h * w, 4 * (h + w));
  cfg.sqrt2 = static_cast<float>(std::sqrt(2.0));
  cfg.octile_k = cfg.sqrt2 - 1.0f;
  const std::string rule = argc > 3 ? argv[3] : "none";
  cfg.rule = rule == "mean" ? CostRule::kMean : rule == "entered" ? CostRule::kEntered : CostRule::kNone;
  std::vector<float> costs(h * w);
  for (int64_t k = 0; k < h * w; ++k) costs[k] = 1.0f + static_cast<float>((static_cast<uint32_t>(k) * 2654435761u >> 16) % 100);
  const float* cells = cfg.rule == CostRule::kNone ? nullptr : costs.data();
  Scratch scratch;
  std::vector<int32_t> path(2 * cfg.max_path);
  bool found;
  int32_t status, path_len, expanded, generated, steps;
  float cost;
  double best = 1e30;
  uint64_t check = 0, n_expanded = 0;
  for (int pass = 0; pass < passes; ++pass) {
    check = 0;
    n_expanded = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (int64_t i = 0; i < q; ++i) {
      const Lane ln{occ.data() + (m == 1 ? 0 : i * h * w), cells, 1.0f, &s[2 * i], &g[2 * i], 0.5f, &found, &status, &cost,
                    path.data(), &path_len, &expanded, &generated, &steps, nullptr};
      SolveLane(cfg, ln, scratch);
      check = check * 1000003 + Bits(cost) + 7 * expanded + 13 * generated + 17 * path_len + status;
      for (int j = 0; j < 2 * path_len; ++j) check = check * 31 + path[j];
      n_expanded += expanded;
    }
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::printf("%s: %.4f ms/query, %.1f expansions/query, %.1f ns/expansion, checksum %016llx\n", argv[1],
              best / q * 1e3, static_cast<double>(n_expanded) / q, best / n_expanded * 1e9,
              static_cast<unsigned long long>(check));
  return 0;
}
