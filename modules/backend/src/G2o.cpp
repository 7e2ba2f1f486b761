#include "orbis/backend/G2o.h"

#include <cstdio>
#include <fstream>
#include <map>

#include "orbis/core/Error.h"

namespace orbis::backend {

std::vector<long> writeG2o(const PoseGraph& graph, const std::string& path) {
  std::ofstream out(path);
  if (!out) throw core::Error("cannot write " + path);
  std::vector<long> ids;
  std::map<long, int> number;
  char line[512];
  for (const auto& [id, S] : graph.poses()) {
    number[id] = static_cast<int>(ids.size());
    ids.push_back(id);
    const Eigen::Quaterniond q(S.R);
    std::snprintf(line, sizeof line, "VERTEX_SE3:QUAT %d %.9f %.9f %.9f %.12f %.12f %.12f %.12f\n", number[id], S.t.x(), S.t.y(),
                  S.t.z(), q.x(), q.y(), q.z(), q.w());
    out << line;
  }
  for (long id : ids)
    if (graph.fixed(id)) out << "FIX " << number[id] << "\n";
  for (const auto& e : graph.edges()) {
    Eigen::Quaterniond q(e.T_from_to.R);
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    std::snprintf(line, sizeof line, "EDGE_SE3:QUAT %d %d %.9f %.9f %.9f %.12f %.12f %.12f %.12f", number.at(e.from),
                  number.at(e.to), e.T_from_to.t.x(), e.T_from_to.t.y(), e.T_from_to.t.z(), q.x(), q.y(), q.z(), q.w());
    out << line;
    // The quaternion's vector part is half the rotation angle: its sigma is half the rotation's.
    const double info_t = 1 / (e.sigma_trans * e.sigma_trans), info_q = 4 / (e.sigma_rot_rad * e.sigma_rot_rad);
    for (int r = 0; r < 6; ++r)
      for (int c = r; c < 6; ++c) {
        const double v = r != c ? 0.0 : (r < 3 ? info_t : info_q);
        std::snprintf(line, sizeof line, " %.6g", v);
        out << line;
      }
    out << "\n";
  }
  if (!out) throw core::Error("error writing " + path);
  return ids;
}

}  // namespace orbis::backend
