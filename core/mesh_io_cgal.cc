// OFF, STL and PLY loading: a pre-flight structure check of our own, then CGAL's polygon-soup
// readers. One of the two translation units that include CGAL (see core/mesh_io_cgal.h).
#include "core/mesh_io_cgal.h"

#include <CGAL/IO/OFF.h>
#include <CGAL/IO/PLY.h>
#include <CGAL/IO/STL.h>
#include <CGAL/Simple_cartesian.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <new>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"

namespace fingersynth::internal {
namespace {

using CgalKernel = CGAL::Simple_cartesian<double>;
using CgalPoint = CgalKernel::Point_3;
using Polygon = std::vector<std::size_t>;

// Debian's Abseil has its own string_view, which std::string_view does not convert to.
absl::string_view Sv(std::string_view s) { return absl::string_view(s.data(), s.size()); }

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}

bool ParseInt(std::string_view token, std::int64_t* value) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, *value);
  return !token.empty() && ptr == end && ec == std::errc();
}

// 0: junk, 1: finite number, 2: non-finite.
int ParseNumber(std::string_view token) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  double value = 0;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, value);
  if (token.empty() || ptr != end) return 0;
  if (ec == std::errc::result_out_of_range) return 2;
  if (ec != std::errc()) return 0;
  return std::isfinite(value) ? 1 : 2;
}

// Tokens of a text, with line numbers; `#` starts a comment when `comments` is set.
class TextCursor {
 public:
  TextCursor(std::string_view text, size_t pos, bool comments)
      : text_(text), pos_(pos), comments_(comments) {}

  // Skips whitespace (newlines included) and comment lines; false at the end of the text.
  bool SkipBlank() {
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (c == '\n') {
        ++line_;
        ++pos_;
      } else if (IsSpace(c)) {
        ++pos_;
      } else if (comments_ && c == '#') {
        while (pos_ < text_.size() && text_[pos_] != '\n') ++pos_;
      } else {
        return true;
      }
    }
    return false;
  }
  bool NextToken(std::string_view* token) {
    if (!SkipBlank()) return false;
    const size_t start = pos_;
    while (pos_ < text_.size() && !IsSpace(text_[pos_]) && !(comments_ && text_[pos_] == '#'))
      ++pos_;
    *token = text_.substr(start, pos_ - start);
    return true;
  }
  // The rest of the current line (after SkipBlank), without its comment; moves to the next line.
  bool NextLine(std::string_view* line) {
    if (!SkipBlank()) return false;
    const size_t nl = text_.find('\n', pos_);
    const size_t end = nl == std::string_view::npos ? text_.size() : nl;
    *line = text_.substr(pos_, end - pos_);
    if (comments_) *line = line->substr(0, line->find('#'));
    pos_ = end;
    return true;
  }
  std::int64_t line() const { return line_; }
  size_t pos() const { return pos_; }

 private:
  std::string_view text_;
  size_t pos_;
  bool comments_;
  std::int64_t line_ = 1;
};

std::vector<std::string_view> SplitWhitespace(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && IsSpace(s[i])) ++i;
    const size_t start = i;
    while (i < s.size() && !IsSpace(s[i])) ++i;
    if (i > start) out.push_back(s.substr(start, i - start));
  }
  return out;
}

absl::Status CheckCounts(const std::string& path, std::int64_t vertices, std::int64_t faces,
                         const MeshLoadOptions& options) {
  if (vertices > options.max_vertices) {
    return absl::ResourceExhaustedError(absl::StrCat(path, ": declares ", vertices,
                                                     " vertices, more than max_vertices (",
                                                     options.max_vertices, ")"));
  }
  if (faces > options.max_faces) {
    return absl::ResourceExhaustedError(absl::StrCat(
        path, ": declares ", faces, " faces, more than max_faces (", options.max_faces, ")"));
  }
  return absl::OkStatus();
}

// ASCII OFF, walked the way CGAL's File_scanner_OFF reads it: a header, then one line per vertex
// and one per face (blank and comment lines skipped).
absl::Status PreflightOff(std::string_view text, const std::string& path,
                          const MeshLoadOptions& options) {
  TextCursor cursor(text, 0, /*comments=*/true);
  auto error = [&](absl::string_view message) {
    return absl::InvalidArgumentError(absl::StrCat(path, ":", cursor.line(), ": ", message));
  };
  std::string_view magic;
  if (!cursor.NextToken(&magic) || !magic.ends_with("OFF")) {
    return error("not an OFF file (expected an 'OFF' header)");
  }
  if (magic.find('n') != std::string_view::npos || magic.find('4') != std::string_view::npos) {
    return error(absl::StrCat("unsupported OFF variant '", Sv(magic), "'"));
  }
  std::int64_t counts[3] = {0, 0, 0};
  for (int k = 0; k < 3; ++k) {
    std::string_view token;
    if (!cursor.NextToken(&token)) return error("truncated OFF header");
    if (k == 0 && token == "BINARY") return error("binary OFF is not supported");
    if (!ParseInt(token, &counts[k]) || counts[k] < 0) {
      return error("malformed OFF header: expected vertex, face and edge counts");
    }
  }
  FS_RETURN_IF_ERROR(CheckCounts(path, counts[0], counts[1], options));
  if (counts[2] > std::numeric_limits<int>::max()) return error("malformed OFF header: edge count");
  // From here on, as CGAL reads it: skip blank and comment lines, then one line per vertex and per
  // face.
  const std::int64_t nv = counts[0], nf = counts[1];
  std::string_view line;
  for (std::int64_t i = 0; i < nv; ++i) {
    if (!cursor.NextLine(&line)) {
      return error(absl::StrCat("truncated: the header declares ", nv, " vertices, found ", i));
    }
    const std::vector<std::string_view> tokens = SplitWhitespace(line);
    if (tokens.size() < 3) return error(absl::StrCat("vertex ", i, " needs x y z"));
    for (std::string_view t : tokens) {
      const int kind = ParseNumber(t);
      if (kind == 0) return error(absl::StrCat("vertex ", i, ": expected a number"));
      if (kind == 2) return error(absl::StrCat("vertex ", i, ": non-finite coordinate"));
    }
  }
  for (std::int64_t i = 0; i < nf; ++i) {
    if (!cursor.NextLine(&line)) {
      return error(absl::StrCat("truncated: the header declares ", nf, " faces, found ", i));
    }
    const std::vector<std::string_view> tokens = SplitWhitespace(line);
    std::int64_t n = 0;
    if (tokens.empty() || !ParseInt(tokens[0], &n) || n < 3 ||
        n > static_cast<std::int64_t>(tokens.size()) - 1) {
      return error(
          absl::StrCat("face ", i, ": expected a vertex count >= 3 followed by that many indices"));
    }
    for (std::int64_t k = 1; k <= n; ++k) {
      std::int64_t index = 0;
      if (!ParseInt(tokens[k], &index) || index < 0 || index >= nv) {
        return error(absl::StrCat("face ", i, ": vertex index '", Sv(tokens[k]),
                                  "' is not an integer in [0, ", nv, ")"));
      }
    }
  }
  return absl::OkStatus();
}

struct PlyProperty {
  std::string name;
  bool list = false;
  int count_type = 0;  // byte size of the list count (lists only)
  bool count_signed = false;
  int type = 0;                // byte size of the value
  std::string_view type_name;  // of the value, canonical ("uint8", "float32", …)
};
struct PlyElement {
  std::string name;
  std::int64_t count = 0;
  std::vector<PlyProperty> properties;
};

// Byte size of a PLY scalar type, 0 if unknown; `is_signed` for integer types.
int PlyTypeSize(std::string_view t, bool* is_signed) {
  *is_signed = true;
  if (t == "char" || t == "int8") return 1;
  if (t == "short" || t == "int16") return 2;
  if (t == "int" || t == "int32" || t == "float" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  *is_signed = false;
  if (t == "uchar" || t == "uint8") return 1;
  if (t == "ushort" || t == "uint16") return 2;
  if (t == "uint" || t == "uint32") return 4;
  return 0;
}

// The canonical name of a PLY scalar type ("" if unknown).
std::string_view PlyTypeName(std::string_view t) {
  for (const auto& [alias, name] : {std::pair<std::string_view, std::string_view>{"char", "int8"},
                                    {"uchar", "uint8"},
                                    {"short", "int16"},
                                    {"ushort", "uint16"},
                                    {"int", "int32"},
                                    {"uint", "uint32"},
                                    {"float", "float32"},
                                    {"double", "float64"}}) {
    if (t == alias || t == name) return name;
  }
  return "";
}

// CGAL's PLY reader (CGAL/IO/PLY.h) finds the properties it reads by name and then assumes their
// type: a vertex coordinate that is not float or double, a colour channel it chose that is not
// uchar, a halfedge source or target that is not uint, or a second property of the same name is a
// null pointer dereference there (found by fuzz/fuzz_mesh.cc). Refuse those here, naming the
// element and property.
absl::Status CheckPlyTypesForCgal(const std::vector<PlyElement>& elements,
                                  const std::string& path) {
  for (const PlyElement& e : elements) {
    auto find = [&](std::string_view name) -> const PlyProperty* {
      for (const PlyProperty& p : e.properties) {
        if (p.name == name) return &p;
      }
      return nullptr;
    };
    auto is = [](const PlyProperty* p, std::string_view type) {
      return p != nullptr && !p->list && p->type_name == type;
    };
    auto refuse = [&](const PlyProperty& p, std::string_view needs) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": element '", e.name, "' property '",
                                                     p.name, "' is ", p.list ? "a list of " : "",
                                                     Sv(p.type_name), ": it must be ", Sv(needs)));
    };
    for (size_t i = 0; i < e.properties.size(); ++i) {
      for (size_t j = 0; j < i; ++j) {
        if (e.properties[i].name == e.properties[j].name) {
          return absl::InvalidArgumentError(absl::StrCat(path, ": element '", e.name,
                                                         "' has two properties named '",
                                                         e.properties[i].name, "'"));
        }
      }
    }
    const bool vertices = e.name == "vertex" || e.name == "vertices";
    if (vertices) {
      for (const char* axis : {"x", "y", "z"}) {
        const PlyProperty* p = find(axis);
        if (p != nullptr && !is(p, "float32") && !is(p, "float64")) {
          return refuse(*p, "float or double");
        }
      }
    }
    if (vertices || e.name == "face" || e.name == "faces") {
      // CGAL's choice: colours when each channel is a uchar under its long or short name, then the
      // long names if "red" is one.
      const bool colours = (is(find("red"), "uint8") || is(find("r"), "uint8")) &&
                           (is(find("green"), "uint8") || is(find("g"), "uint8")) &&
                           (is(find("blue"), "uint8") || is(find("b"), "uint8"));
      if (colours) {
        static constexpr const char* kLong[] = {"red", "green", "blue"};
        static constexpr const char* kShort[] = {"r", "g", "b"};
        const char* const* channels = is(find("red"), "uint8") ? kLong : kShort;
        for (int c = 0; c < 3; ++c) {
          const PlyProperty* p = find(channels[c]);
          if (p != nullptr && !is(p, "uint8")) return refuse(*p, "uchar (a colour channel)");
        }
      }
    }
    if (e.name == "halfedge") {
      for (const char* end : {"source", "target"}) {
        const PlyProperty* p = find(end);
        if (p != nullptr && !is(p, "uint32")) return refuse(*p, "uint");
      }
    }
  }
  return absl::OkStatus();
}

// PLY: parses the header and walks every element of the body (ASCII or binary) so that a list count
// larger than the file is refused here rather than allocated by CGAL.
absl::Status PreflightPly(std::string_view text, const std::string& path,
                          const MeshLoadOptions& options) {
  auto error = [&](std::int64_t line, absl::string_view message) {
    return absl::InvalidArgumentError(absl::StrCat(path, ":", line, ": ", message));
  };
  size_t pos = 0;
  std::int64_t line_no = 0;
  std::vector<PlyElement> elements;
  enum { kUnknown, kAscii, kBinaryLittle, kBinaryBig } format = kUnknown;
  bool header_done = false;
  while (pos < text.size() && !header_done) {
    const size_t nl = text.find('\n', pos);
    if (nl == std::string_view::npos) break;
    std::string_view line = text.substr(pos, nl - pos);
    pos = nl + 1;
    ++line_no;
    const std::vector<std::string_view> t = SplitWhitespace(line);
    if (line_no == 1) {
      if (t.size() != 1 || t[0] != "ply") return error(1, "not a PLY file (expected 'ply')");
      continue;
    }
    if (t.empty() || t[0] == "comment" || t[0] == "obj_info") continue;
    if (t[0] == "end_header") {
      header_done = true;
    } else if (t[0] == "format") {
      if (t.size() < 2) return error(line_no, "malformed format line");
      if (t[1] == "ascii") {
        format = kAscii;
      } else if (t[1] == "binary_little_endian") {
        format = kBinaryLittle;
      } else if (t[1] == "binary_big_endian") {
        format = kBinaryBig;
      } else {
        return error(line_no, "unknown PLY format");
      }
    } else if (t[0] == "element") {
      std::int64_t count = 0;
      if (t.size() != 3 || !ParseInt(t[2], &count) || count < 0) {
        return error(line_no, "malformed element line");
      }
      elements.push_back({std::string(t[1]), count, {}});
    } else if (t[0] == "property") {
      if (elements.empty()) return error(line_no, "property before any element");
      PlyProperty p;
      bool ignored = false;
      if (t.size() == 5 && t[1] == "list") {
        p.name = std::string(t[4]);
        p.list = true;
        p.count_type = PlyTypeSize(t[2], &p.count_signed);
        p.type = PlyTypeSize(t[3], &ignored);
        p.type_name = PlyTypeName(t[3]);
        if (p.count_type == 0 || p.type == 0 || t[2] == "float" || t[2] == "double" ||
            t[2] == "float32" || t[2] == "float64") {
          return error(line_no, "malformed list property");
        }
      } else if (t.size() == 3) {
        p.name = std::string(t[2]);
        p.type = PlyTypeSize(t[1], &ignored);
        p.type_name = PlyTypeName(t[1]);
        if (p.type == 0)
          return error(line_no, absl::StrCat("unknown property type '", Sv(t[1]), "'"));
      } else {
        return error(line_no, "malformed property line");
      }
      elements.back().properties.push_back(p);
    } else {
      return error(line_no, absl::StrCat("unexpected header line"));
    }
  }
  if (!header_done) return error(line_no, "truncated PLY header (no end_header)");
  if (format == kUnknown) return error(line_no, "PLY header has no format line");
  FS_RETURN_IF_ERROR(CheckPlyTypesForCgal(elements, path));
  std::int64_t nv = 0, nf = 0;
  for (const PlyElement& e : elements) {
    if (e.name == "vertex" || e.name == "vertices") nv = e.count;
    if (e.name == "face" || e.name == "faces") nf = e.count;
  }
  FS_RETURN_IF_ERROR(CheckCounts(path, nv, nf, options));

  if (format == kAscii) {
    TextCursor cursor(text, pos, /*comments=*/false);
    for (const PlyElement& e : elements) {
      for (std::int64_t i = 0; i < e.count; ++i) {
        for (const PlyProperty& p : e.properties) {
          std::string_view token;
          if (!cursor.NextToken(&token)) {
            return error(line_no + cursor.line() - 1,
                         absl::StrCat("truncated: element '", e.name, "' item ", i));
          }
          std::int64_t n = 1;
          if (p.list) {
            if (!ParseInt(token, &n) || n < 0) {
              return error(line_no + cursor.line(),
                           absl::StrCat("element '", e.name, "' item ", i, ": bad list count"));
            }
          } else if (ParseNumber(token) != 1) {
            return error(line_no + cursor.line(),
                         absl::StrCat("element '", e.name, "' item ", i, ": expected a number"));
          }
          for (std::int64_t k = 0; p.list && k < n; ++k) {
            if (!cursor.NextToken(&token)) {
              return error(line_no + cursor.line() - 1,
                           absl::StrCat("truncated: element '", e.name, "' item ", i));
            }
            if (ParseNumber(token) != 1) {
              return error(line_no + cursor.line(),
                           absl::StrCat("element '", e.name, "' item ", i, ": expected a number"));
            }
          }
        }
      }
    }
    return absl::OkStatus();
  }
  // Binary: walk the byte layout.
  const bool big = format == kBinaryBig;
  for (const PlyElement& e : elements) {
    for (std::int64_t i = 0; i < e.count; ++i) {
      for (const PlyProperty& p : e.properties) {
        auto truncated = [&] {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": truncated binary PLY in element '", e.name, "' item ", i));
        };
        if (!p.list) {
          if (text.size() - pos < static_cast<size_t>(p.type)) return truncated();
          pos += p.type;
          continue;
        }
        if (text.size() - pos < static_cast<size_t>(p.count_type)) return truncated();
        std::uint64_t raw = 0;
        for (int b = 0; b < p.count_type; ++b) {
          const auto byte =
              static_cast<unsigned char>(text[pos + (big ? b : p.count_type - 1 - b)]);
          raw = (raw << 8) | byte;
        }
        pos += p.count_type;
        std::int64_t n = static_cast<std::int64_t>(raw);
        if (p.count_signed && (raw >> (8 * p.count_type - 1)) != 0) n = -1;
        if (n < 0) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": negative list count in element '", e.name, "' item ", i));
        }
        if (static_cast<std::uint64_t>(n) > (text.size() - pos) / static_cast<size_t>(p.type)) {
          return truncated();
        }
        pos += static_cast<size_t>(n) * p.type;
      }
    }
  }
  return absl::OkStatus();
}

absl::Status PreflightStl(std::string_view text, const std::string& path,
                          const MeshLoadOptions& options) {
  size_t i = 0;
  while (i < text.size() && IsSpace(text[i])) ++i;
  const bool says_solid = text.substr(i, 5) == "solid";
  std::uint32_t n = 0;
  if (text.size() >= 84)
    std::memcpy(&n, text.data() + 80, 4);  // little-endian hosts only (x86, ARM)
  const bool binary_size_matches = text.size() >= 84 && text.size() == 84 + 50ull * n;
  if (says_solid && !binary_size_matches)
    return absl::OkStatus();                      // ASCII; bounded by the file size
  if (i == text.size()) return absl::OkStatus();  // empty: "no faces" later
  if (text.size() < 84) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": truncated binary STL (", text.size(), " bytes, header needs 84)"));
  }
  FS_RETURN_IF_ERROR(CheckCounts(path, 0, n, options));
  if (!binary_size_matches && text.size() < 84 + 50ull * n) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": truncated binary STL: the header declares ", n,
                     " triangles, the file has room for ", (text.size() - 84) / 50));
  }
  // CGAL merges equal corners through a std::map, where a NaN compares equal to anything and would
  // be silently merged into another vertex: refuse non-finite corners here.
  for (std::uint32_t t = 0; t < n; ++t) {
    for (int k = 0; k < 9; ++k) {
      float value = 0;
      std::memcpy(&value, text.data() + 84 + 50ull * t + 12 + 4 * k, 4);
      if (!std::isfinite(value)) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": triangle ", t, " has a non-finite vertex coordinate"));
      }
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<TriangleMesh> SoupToMesh(const std::vector<CgalPoint>& points,
                                        const std::vector<Polygon>& polygons,
                                        const std::string& path, const MeshLoadOptions& options) {
  FS_RETURN_IF_ERROR(CheckCounts(path, static_cast<std::int64_t>(points.size()), 0, options));
  TriangleMesh mesh;
  mesh.source = path;
  mesh.vertices.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Vec3 v = Vec3(points[i].x(), points[i].y(), points[i].z()) * options.unit_scale;
    if (!v.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": vertex ", i, " is not finite"));
    }
    mesh.vertices.push_back(v);
  }
  for (size_t f = 0; f < polygons.size(); ++f) {
    const Polygon& poly = polygons[f];
    if (poly.size() < 3) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": face ", f, " has ", poly.size(), " vertices, at least 3 needed"));
    }
    for (std::size_t index : poly) {
      if (index >= points.size()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": face ", f, " references vertex ",
                                                       index, ", but there are ", points.size(),
                                                       " vertices"));
      }
    }
    if (mesh.faces.size() + poly.size() - 2 > static_cast<size_t>(options.max_faces)) {
      return absl::ResourceExhaustedError(
          absl::StrCat(path, ": more than max_faces (", options.max_faces, ") triangles"));
    }
    for (size_t k = 1; k + 1 < poly.size(); ++k) {
      mesh.faces.emplace_back(static_cast<int>(poly[0]), static_cast<int>(poly[k]),
                              static_cast<int>(poly[k + 1]));
    }
  }
  FS_RETURN_IF_ERROR(FinalizeMesh(&mesh, options));
  return mesh;
}

}  // namespace

absl::StatusOr<TriangleMesh> ReadPolygonSoupWithCgal(const std::string& path,
                                                     const MeshLoadOptions& options) {
  FS_RETURN_IF_ERROR(WithContext(options.Validate(), path));
  const std::string ext = absl::AsciiStrToLower(std::filesystem::path(path).extension().string());
  if (ext != ".off" && ext != ".stl" && ext != ".ply") {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not an OFF, STL or PLY file name"));
  }
  FS_ASSIGN_OR_RETURN(const std::string text, ReadMeshFile(path, options));
  if (ext == ".off") FS_RETURN_IF_ERROR(PreflightOff(text, path, options));
  if (ext == ".ply") FS_RETURN_IF_ERROR(PreflightPly(text, path, options));
  if (ext == ".stl") FS_RETURN_IF_ERROR(PreflightStl(text, path, options));

  std::vector<CgalPoint> points;
  std::vector<Polygon> polygons;
  bool ok = false;
  try {
    std::istringstream in(text, std::ios::in | std::ios::binary);
    if (ext == ".off") {
      ok = CGAL::IO::read_OFF(in, points, polygons, CGAL::parameters::verbose(false));
    } else if (ext == ".ply") {
      CGAL::IO::set_mode(in, CGAL::IO::BINARY);
      ok = CGAL::IO::read_PLY(in, points, polygons, CGAL::parameters::verbose(false));
    } else {
      CGAL::IO::set_mode(in, CGAL::IO::BINARY);
      ok = CGAL::IO::read_STL(in, points, polygons, CGAL::parameters::verbose(false));
    }
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(absl::StrCat(path, ": out of memory while reading"));
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": CGAL failed to read the file: ", e.what()));
  }
  if (!ok) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": malformed ",
                                                   absl::AsciiStrToUpper(ext.substr(1)),
                                                   " file (CGAL could not read it)"));
  }
  return SoupToMesh(points, polygons, path, options);
}

}  // namespace fingersynth::internal
