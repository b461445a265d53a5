#include "core/mesh.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "absl/strings/ascii.h"
#include "core/file_io.h"
#include "core/mesh_io_cgal.h"

namespace fingersynth {
namespace {

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// Pops the next whitespace-separated token off `s`; false when none is left.
bool NextToken(std::string_view* s, std::string_view* token) {
  size_t i = 0;
  while (i < s->size() && IsSpace((*s)[i])) ++i;
  size_t j = i;
  while (j < s->size() && !IsSpace((*s)[j])) ++j;
  *token = s->substr(i, j - i);
  s->remove_prefix(j);
  return !token->empty();
}

// A token quoted for an error message: at most 32 characters, non-printable bytes shown as '?'.
std::string Quote(std::string_view token) {
  std::string out = "'";
  for (size_t i = 0; i < token.size() && i < 32; ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (token.size() > 32) out += "...";
  return out + "'";
}

enum class NumberResult { kOk, kJunk, kNonFinite };

// Parses a whole token as a double; a leading '+' is accepted.
NumberResult ParseDouble(std::string_view token, double* value) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  if (token.empty() || token[0] == '+') return NumberResult::kJunk;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, *value);
  if (ptr != end) return NumberResult::kJunk;
  if (ec == std::errc::result_out_of_range) return NumberResult::kNonFinite;
  if (ec != std::errc()) return NumberResult::kJunk;
  return std::isfinite(*value) ? NumberResult::kOk : NumberResult::kNonFinite;
}

// Parses a whole token as an integer; a leading '+' is accepted. On overflow, returns false with
// `*overflow` set.
bool ParseInt(std::string_view token, std::int64_t* value, bool* overflow) {
  *overflow = false;
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  if (token.empty() || token[0] == '+') return false;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, *value);
  if (ptr != end) return false;
  if (ec == std::errc::result_out_of_range) {
    *overflow = true;
    return false;
  }
  return ec == std::errc();
}

class ObjParser {
 public:
  ObjParser(std::string_view text, const std::string& name, const MeshLoadOptions& options)
      : text_(text), name_(name), options_(options) {}

  absl::StatusOr<TriangleMesh> Parse() {
    mesh_.source = name_;
    std::string joined;
    while (pos_ < text_.size()) {
      std::string_view line = NextPhysicalLine();
      const std::int64_t statement_line = line_;
      // Line continuation: a trailing backslash joins the next physical line (not on comment lines,
      // which may end in a Windows path).
      const size_t first = line.find_first_not_of(" \t");
      const bool comment = first != std::string_view::npos && line[first] == '#';
      if (!comment && !line.empty() && line.back() == '\\') {
        joined.assign(line.substr(0, line.size() - 1));
        while (pos_ < text_.size()) {
          const std::string_view next = NextPhysicalLine();
          joined += ' ';
          joined.append(next);
          if (joined.back() != '\\') break;
          joined.pop_back();
        }
        if (!joined.empty() && joined.back() == '\\') joined.pop_back();
        line = joined;
      }
      if (const size_t hash = line.find('#'); hash != std::string_view::npos) {
        line = line.substr(0, hash);
      }
      std::string_view keyword;
      if (!NextToken(&line, &keyword)) continue;
      absl::Status status;
      if (keyword == "v") {
        status = ParseVertex(line, statement_line);
      } else if (keyword == "f" || keyword == "fo") {
        status = ParseFace(line, statement_line);
      }
      // Everything else (vt, vn, vp, g, o, s, usemtl, mtllib, l, p, unknown statements) is ignored.
      if (!status.ok()) return status;
    }
    if (max_index_ > static_cast<std::int64_t>(mesh_.vertices.size())) {
      return Error(max_index_line_,
                   absl::StrCat("vertex index ", max_index_, " is out of range (the file has ",
                                mesh_.vertices.size(), " vertices)"));
    }
    FS_RETURN_IF_ERROR(FinalizeMesh(&mesh_, options_));
    return std::move(mesh_);
  }

 private:
  // Returns the next line without its '\n' and trailing '\r'; advances the line number.
  std::string_view NextPhysicalLine() {
    const size_t nl = text_.find('\n', pos_);
    const size_t end = nl == std::string_view::npos ? text_.size() : nl;
    std::string_view line = text_.substr(pos_, end - pos_);
    pos_ = nl == std::string_view::npos ? text_.size() : nl + 1;
    ++line_;
    while (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    return line;
  }

  absl::Status Error(std::int64_t line, absl::string_view message) const {
    return absl::InvalidArgumentError(absl::StrCat(name_, ":", line, ": ", message));
  }

  absl::Status ParseVertex(std::string_view rest, std::int64_t line) {
    if (mesh_.vertices.size() >= static_cast<size_t>(options_.max_vertices)) {
      return absl::ResourceExhaustedError(
          absl::StrCat(name_, ":", line, ": more than ", options_.max_vertices,
                       " vertices (MeshLoadOptions::max_vertices)"));
    }
    double xyz[3] = {0, 0, 0};
    int count = 0;
    std::string_view token;
    while (NextToken(&rest, &token)) {
      double value = 0;
      switch (ParseDouble(token, &value)) {
        case NumberResult::kJunk:
          return Error(line, absl::StrCat("expected a number, found ", Quote(token)));
        case NumberResult::kNonFinite:
          return Error(line, absl::StrCat("non-finite vertex coordinate ", Quote(token)));
        case NumberResult::kOk:
          break;
      }
      // The optional w or colour values after x y z are checked but ignored.
      if (count < 3) xyz[count] = value;
      ++count;
    }
    if (count < 3) {
      return Error(line, absl::StrCat("a vertex needs x y z, found ", count, " number(s)"));
    }
    const Vec3 v = Vec3(xyz[0], xyz[1], xyz[2]) * options_.unit_scale;
    if (!v.allFinite()) return Error(line, "vertex coordinate overflows after scaling");
    mesh_.vertices.push_back(v);
    return absl::OkStatus();
  }

  // Resolves one face token (v, v/vt, v//vn, v/vt/vn) to a 0-based vertex index.
  absl::Status ParseFaceToken(std::string_view token, std::int64_t line, int* index) {
    std::string_view parts[3];
    int n_parts = 0;
    size_t start = 0;
    while (true) {
      const size_t slash = token.find('/', start);
      if (n_parts == 3) return Error(line, absl::StrCat("malformed face vertex ", Quote(token)));
      parts[n_parts++] =
          token.substr(start, slash == std::string_view::npos ? token.npos : slash - start);
      if (slash == std::string_view::npos) break;
      start = slash + 1;
    }
    std::int64_t value = 0;
    bool overflow = false;
    // Texture and normal indices are checked for syntax only: they are not used.
    for (int k = 1; k < n_parts; ++k) {
      if (!parts[k].empty() && !ParseInt(parts[k], &value, &overflow) && !overflow) {
        return Error(line, absl::StrCat("malformed face vertex ", Quote(token)));
      }
    }
    if (!ParseInt(parts[0], &value, &overflow)) {
      if (overflow)
        return Error(line, absl::StrCat("vertex index ", Quote(parts[0]), " is out of range"));
      return Error(line, absl::StrCat("expected a vertex index, found ", Quote(token)));
    }
    const auto n = static_cast<std::int64_t>(mesh_.vertices.size());
    if (value == 0) return Error(line, "vertex index 0 is invalid (OBJ indices start at 1)");
    if (value < 0) {
      if (value < -n) {
        return Error(line, absl::StrCat("relative vertex index ", value, " is out of range (", n,
                                        " vertices defined so far)"));
      }
      *index = static_cast<int>(n + value);
      return absl::OkStatus();
    }
    // Positive indices may refer forward; they are checked against the final count after parsing.
    if (value > options_.max_vertices) {
      return Error(line, absl::StrCat("vertex index ", value, " is out of range (max_vertices is ",
                                      options_.max_vertices, ")"));
    }
    if (value > max_index_) {
      max_index_ = value;
      max_index_line_ = line;
    }
    *index = static_cast<int>(value - 1);
    return absl::OkStatus();
  }

  absl::Status ParseFace(std::string_view rest, std::int64_t line) {
    polygon_.clear();
    std::string_view token;
    while (NextToken(&rest, &token)) {
      int index = 0;
      FS_RETURN_IF_ERROR(ParseFaceToken(token, line, &index));
      polygon_.push_back(index);
      // Checked per vertex so that one enormous polygon cannot exhaust memory either.
      if (polygon_.size() > 2 &&
          mesh_.faces.size() + polygon_.size() - 2 > static_cast<size_t>(options_.max_faces)) {
        return absl::ResourceExhaustedError(absl::StrCat(name_, ":", line, ": more than ",
                                                         options_.max_faces,
                                                         " faces (MeshLoadOptions::max_faces)"));
      }
    }
    if (polygon_.size() < 3) {
      return Error(line, absl::StrCat("a face needs at least 3 vertices, found ", polygon_.size()));
    }
    for (size_t k = 1; k + 1 < polygon_.size(); ++k) {
      mesh_.faces.emplace_back(polygon_[0], polygon_[k], polygon_[k + 1]);
    }
    return absl::OkStatus();
  }

  std::string_view text_;
  const std::string& name_;
  const MeshLoadOptions& options_;
  TriangleMesh mesh_;
  size_t pos_ = 0;
  std::int64_t line_ = 0;
  std::int64_t max_index_ = 0;
  std::int64_t max_index_line_ = 0;
  std::vector<int> polygon_;
};

}  // namespace

absl::Status MeshLoadOptions::Validate() const {
  if (!std::isfinite(unit_scale) || unit_scale <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("MeshLoadOptions.unit_scale must be finite and > 0, got ", unit_scale));
  }
  if (!std::isfinite(degenerate_area_m2) || degenerate_area_m2 < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "MeshLoadOptions.degenerate_area_m2 must be finite and >= 0, got ", degenerate_area_m2));
  }
  if (max_vertices < 0 || max_faces < 0 || max_file_bytes < 0) {
    return absl::InvalidArgumentError(
        "MeshLoadOptions.max_vertices, max_faces and max_file_bytes must be >= 0");
  }
  if (!(max_coordinate_m > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("MeshLoadOptions.max_coordinate_m must be > 0, got ", max_coordinate_m));
  }
  return absl::OkStatus();
}

Eigen::AlignedBox3d TriangleMesh::Bounds() const {
  Eigen::AlignedBox3d box;  // empty
  for (const Vec3& v : vertices) box.extend(v);
  return box;
}

absl::Status FinalizeMesh(TriangleMesh* mesh, const MeshLoadOptions& options) {
  const std::string name = mesh->source.empty() ? std::string("<mesh>") : mesh->source;
  FS_RETURN_IF_ERROR(WithContext(options.Validate(), name));
  if (mesh->vertices.size() > static_cast<size_t>(options.max_vertices)) {
    return absl::ResourceExhaustedError(absl::StrCat(name, ": ", mesh->vertices.size(),
                                                     " vertices exceed max_vertices (",
                                                     options.max_vertices, ")"));
  }
  if (mesh->faces.size() > static_cast<size_t>(options.max_faces)) {
    return absl::ResourceExhaustedError(absl::StrCat(
        name, ": ", mesh->faces.size(), " faces exceed max_faces (", options.max_faces, ")"));
  }
  const auto n = static_cast<std::int64_t>(mesh->vertices.size());
  for (std::int64_t i = 0; i < n; ++i) {
    if (!mesh->vertices[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": vertex ", i, " is not finite"));
    }
    if (mesh->vertices[i].cwiseAbs().maxCoeff() > options.max_coordinate_m) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": vertex ", i, " has a coordinate beyond ±", options.max_coordinate_m,
                       " m (MeshLoadOptions::max_coordinate_m)"));
    }
  }
  size_t kept = 0;
  int dropped = 0;
  for (size_t f = 0; f < mesh->faces.size(); ++f) {
    const Eigen::Vector3i face = mesh->faces[f];
    for (int k = 0; k < 3; ++k) {
      if (face[k] < 0 || face[k] >= n) {
        return absl::InvalidArgumentError(absl::StrCat(name, ": face ", f, " references vertex ",
                                                       face[k], ", but there are ", n,
                                                       " vertices"));
      }
    }
    bool degenerate = face[0] == face[1] || face[1] == face[2] || face[2] == face[0];
    if (!degenerate) {
      const Vec3& a = mesh->vertices[face[0]];
      const double area =
          0.5 * (mesh->vertices[face[1]] - a).cross(mesh->vertices[face[2]] - a).norm();
      degenerate = !(area >= options.degenerate_area_m2);
    }
    if (degenerate) {
      ++dropped;
    } else {
      mesh->faces[kept++] = face;
    }
  }
  mesh->faces.resize(kept);
  mesh->dropped_degenerate_faces = dropped;
  if (mesh->faces.empty()) {
    return absl::InvalidArgumentError(
        dropped > 0 ? absl::StrCat(name, ": no faces left after dropping ", dropped, " degenerate")
                    : absl::StrCat(name, ": no faces"));
  }
  // Edge statistics: sort the undirected edges and count how often each occurs.
  std::vector<std::uint64_t> edges;
  edges.reserve(mesh->faces.size() * 3);
  for (const Eigen::Vector3i& face : mesh->faces) {
    for (int k = 0; k < 3; ++k) {
      const auto i = static_cast<std::uint32_t>(face[k]);
      const auto j = static_cast<std::uint32_t>(face[(k + 1) % 3]);
      edges.push_back((std::uint64_t{std::min(i, j)} << 32) | std::max(i, j));
    }
  }
  std::sort(edges.begin(), edges.end());
  int boundary = 0, nonmanifold = 0;
  for (size_t i = 0; i < edges.size();) {
    size_t j = i + 1;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    if (j - i == 1) ++boundary;
    if (j - i >= 3) ++nonmanifold;
    i = j;
  }
  mesh->boundary_edges = boundary;
  mesh->nonmanifold_edges = nonmanifold;
  return absl::OkStatus();
}

absl::StatusOr<TriangleMesh> ParseObj(std::string_view text, const std::string& name,
                                      const MeshLoadOptions& options) {
  FS_RETURN_IF_ERROR(WithContext(options.Validate(), name));
  return ObjParser(text, name, options).Parse();
}

namespace internal {

absl::StatusOr<std::string> ReadMeshFile(const std::string& path, const MeshLoadOptions& options) {
  return ReadTextFile(path, static_cast<size_t>(options.max_file_bytes));
}

}  // namespace internal

absl::StatusOr<TriangleMesh> LoadMesh(const std::string& path, const MeshLoadOptions& options) {
  FS_RETURN_IF_ERROR(WithContext(options.Validate(), path));
  const std::string ext = absl::AsciiStrToLower(std::filesystem::path(path).extension().string());
  if (ext == ".obj") {
    FS_ASSIGN_OR_RETURN(const std::string text, internal::ReadMeshFile(path, options));
    return ParseObj(text, path, options);
  }
  if (ext == ".off" || ext == ".stl" || ext == ".ply") {
    return internal::ReadPolygonSoupWithCgal(path, options);
  }
  return absl::InvalidArgumentError(absl::StrCat(path, ": unsupported mesh format '", ext,
                                                 "' (expected .obj, .off, .stl or .ply)"));
}

}  // namespace fingersynth
