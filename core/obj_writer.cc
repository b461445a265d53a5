#include "core/obj_writer.h"

#include <array>
#include <charconv>
#include <cmath>
#include <limits>
#include <string_view>
#include <system_error>

#include "core/file_io.h"

namespace fingersynth {
namespace {

// Shortest round-trip text of a double.
std::string_view ShortestText(double x, std::array<char, 32>* buffer) {
  const auto [end, ec] = std::to_chars(buffer->data(), buffer->data() + buffer->size(), x);
  if (ec != std::errc()) return "nan";  // cannot happen for a 32-character buffer
  return std::string_view(buffer->data(), static_cast<size_t>(end - buffer->data()));
}

// Appends the file value for coordinate v (metres): see the header. The product x * scale is
// monotone in x, and near v / scale successive doubles x change it by 0.5 to 2 ulp of v, so an
// exact file value, if any exists, is within a few ulps of v / scale.
void AppendCoordinate(double v, double scale, std::string* out) {
  std::array<char, 32> buffer;
  if (scale == 1.0 || !std::isfinite(v)) {
    out->append(ShortestText(v, &buffer));
    return;
  }
  const double x0 = v / scale;
  constexpr int kReach = 4;
  std::array<double, 2 * kReach + 1> candidates;
  candidates[0] = x0;
  double up = x0, down = x0;
  for (int k = 1; k <= kReach; ++k) {
    up = std::nextafter(up, std::numeric_limits<double>::infinity());
    down = std::nextafter(down, -std::numeric_limits<double>::infinity());
    candidates[2 * k - 1] = up;
    candidates[2 * k] = down;
  }
  std::string best;
  double best_error = std::numeric_limits<double>::infinity();
  bool best_exact = false;
  for (const double x : candidates) {  // closest to x0 first, so ties keep the closer value
    const double error = std::abs(x * scale - v);
    const bool exact = x * scale == v;
    if (best_exact && !exact) continue;
    const std::string_view text = ShortestText(x, &buffer);
    if (exact ? (!best_exact || text.size() < best.size()) : error < best_error) {
      best.assign(text);
      best_error = error;
      best_exact = exact;
    }
  }
  out->append(best);
}

}  // namespace

std::string FormatObj(const TriangleMesh& mesh, double unit_scale, const std::string& comment) {
  std::string out;
  out.reserve(64 + mesh.vertices.size() * 40 + mesh.faces.size() * 24);
  if (!comment.empty()) {
    std::string_view rest = comment;
    while (true) {
      const size_t nl = rest.find('\n');
      std::string_view line = rest.substr(0, nl);
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      out += line.empty() ? "#\n" : absl::StrCat("# ", std::string(line), "\n");
      if (nl == std::string_view::npos) break;
      rest.remove_prefix(nl + 1);
    }
  }
  std::array<char, 32> buffer;
  out += "# unit: ";
  out.append(ShortestText(unit_scale, &buffer));
  out += absl::StrCat(" m per file unit; ", mesh.vertices.size(), " vertices, ", mesh.faces.size(),
                      " triangles\n");
  for (const Vec3& v : mesh.vertices) {
    out += "v ";
    AppendCoordinate(v.x(), unit_scale, &out);
    out += ' ';
    AppendCoordinate(v.y(), unit_scale, &out);
    out += ' ';
    AppendCoordinate(v.z(), unit_scale, &out);
    out += '\n';
  }
  for (const Eigen::Vector3i& f : mesh.faces) {
    absl::StrAppend(&out, "f ", f[0] + 1, " ", f[1] + 1, " ", f[2] + 1, "\n");
  }
  return out;
}

absl::Status WriteObj(const TriangleMesh& mesh, const std::string& path, double unit_scale,
                      const std::string& comment) {
  if (!std::isfinite(unit_scale) || unit_scale <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": unit_scale must be finite and > 0, got ", unit_scale));
  }
  const auto n = static_cast<long long>(mesh.vertices.size());
  for (long long i = 0; i < n; ++i) {
    const Vec3& v = mesh.vertices[static_cast<size_t>(i)];
    if (!v.allFinite() || !(v / unit_scale).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": vertex ", i, " is not finite (in file units)"));
    }
  }
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int index = mesh.faces[f][k];
      if (index < 0 || index >= n) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": face ", f, " references vertex ",
                                                       index, ", but there are ", n, " vertices"));
      }
    }
  }
  return WriteFileAtomically(path, FormatObj(mesh, unit_scale, comment));
}

}  // namespace fingersynth
