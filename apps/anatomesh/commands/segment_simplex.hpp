#pragma once
// `anatomesh segment simplex IMAGE OUT_MESH ...`: deformable 2-simplex mesh segmentation.
// Declared here and hooked into the `segment` command (segment_commands.cpp) as a subcommand.
#include "command.hpp"

#include <optional>
#include <string>

namespace anatomesh::cli {

struct SimplexArgs {
  std::string image, out_mesh, init = "", init_mesh, init_mask, external = "gradient";
  std::string polarity = "bright", scheme = "explicit", regularity = "c2", schedule;
  std::string labels_out, trace;
  int vertices = 1280, rigidity = 1, levels = 1, iterations = 200;
  double threshold = 0, range = 10, sigma = 1.0, alpha = 0.3, beta = 0.5, damping = 0.35;
  std::optional<double> locality; ///< --locality (unset: the default schedule)
  double balloon = 0;
  // External-force options (engineer D): --window LO,HI, --inside/--outside MEAN,SD, --edges, --band.
  std::string window, inside, outside, edges;
  double band = 0;
  // Adaptive refinement / mesh levels (engineer E): --adapt, --target-edge, --adapt-every,
  // --adapt-rounds, --adapt-curvature, --adapt-elongation, --refine-levels.
  bool adapt = false;
  bool assume_ras = false; ///< --assume-ras: an undeclared --init-mesh is RAS
  bool allow_external_data = false; ///< --allow-external-data
  double target_edge = 0, adapt_curvature = 0, adapt_elongation = 3.0;
  int adapt_every = 20, adapt_rounds = 3;
  std::string refine_levels;
  std::string adapt_tuning; ///< an --adapt-* option given (its name), for the check of --adapt
  std::string edge_option;  ///< --threshold or --polarity given (its name), for the region force
  // Self-intersection: --self-intersection prevent|refuse, --check-every N.
  std::string self_intersection = "prevent";
  int check_every = 50;
};

void add_simplex_options(CLI::App* sub, SimplexArgs& a);
void run_simplex(Context& ctx, const SimplexArgs& a);

} // namespace anatomesh::cli
