#include "core/bvh.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/file_io.h"
#include "core/status.h"

namespace fingersynth {

absl::Status BvhReadOptions::Validate() const {
  if (!std::isfinite(unit_scale) || unit_scale <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("BvhReadOptions.unit_scale must be finite and > 0, got ", unit_scale));
  }
  if (max_frames <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("BvhReadOptions.max_frames must be > 0, got ", max_frames));
  }
  if (max_joints <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("BvhReadOptions.max_joints must be > 0, got ", max_joints));
  }
  return absl::OkStatus();
}

namespace {

// Text is handled as absl::string_view: Debian's Abseil is built with its own string_view class,
// which std::string_view does not convert to.

// -------------------------------------------------------------------------------------------------
// Tokenizer: maximal runs of non-whitespace characters; '{' and '}' are tokens of their own. Lines
// are counted at LF, CRLF and lone CR.

struct Token {
  absl::string_view text;  // empty at end of input
  int line = 0;
  bool eof() const { return text.empty(); }
};

class Tokenizer {
 public:
  explicit Tokenizer(absl::string_view text) : text_(text) {
    // A UTF-8 byte order mark is not part of the first token.
    if (absl::StartsWith(text_, "\xEF\xBB\xBF")) pos_ = 3;
  }

  Token Next() {
    Token t = Peek();
    pos_ = peek_end_;
    line_ = peek_end_line_;
    has_peek_ = false;
    if (!t.eof()) last_line_ = t.line;
    return t;
  }

  const Token& Peek() {
    if (has_peek_) return peek_;
    size_t p = pos_;
    int line = line_;
    const size_t n = text_.size();
    while (p < n) {
      const char c = text_[p];
      if (c == '\n') {
        ++line;
      } else if (c == '\r') {
        if (p + 1 >= n || text_[p + 1] != '\n') ++line;  // lone CR; a CRLF counts at its LF
      } else if (c != ' ' && c != '\t' && c != '\v' && c != '\f') {
        break;
      }
      ++p;
    }
    const size_t begin = p;
    if (p < n && (text_[p] == '{' || text_[p] == '}')) {
      ++p;
    } else {
      while (p < n) {
        const char c = text_[p];
        if (c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f' || c == '{' ||
            c == '}') {
          break;
        }
        ++p;
      }
    }
    peek_ = Token{text_.substr(begin, p - begin), line};
    peek_end_ = p;
    peek_end_line_ = line;
    has_peek_ = true;
    return peek_;
  }

  // Line of the last token returned by Next() (1 before any), for errors at the end of the input.
  int last_line() const { return last_line_; }
  // Characters not yet consumed.
  size_t remaining() const { return text_.size() - pos_; }

 private:
  absl::string_view text_;
  size_t pos_ = 0;
  int line_ = 1;
  int last_line_ = 1;
  bool has_peek_ = false;
  Token peek_;
  size_t peek_end_ = 0;
  int peek_end_line_ = 1;
};

// A token for an error message: quoted, escaped, at most 40 bytes.
std::string Quote(absl::string_view s) {
  constexpr size_t kMax = 40;
  const bool cut = s.size() > kMax;
  return absl::StrCat("'", absl::CHexEscape(s.substr(0, kMax)), cut ? "...'" : "'");
}

bool Equals(absl::string_view a, absl::string_view b) { return absl::EqualsIgnoreCase(a, b); }

// Offset of the first byte of `s` that does not start a well-formed UTF-8 sequence (RFC 3629: no
// overlong forms, no surrogates, nothing above U+10FFFF, nothing cut short), or npos.
size_t InvalidUtf8At(absl::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      ++i;
      continue;
    }
    size_t n = 0;                        // continuation bytes
    unsigned char lo = 0x80, hi = 0xBF;  // range of the first continuation byte
    if (c >= 0xC2 && c <= 0xDF) {
      n = 1;
    } else if (c >= 0xE0 && c <= 0xEF) {
      n = 2;
      if (c == 0xE0) lo = 0xA0;  // overlong
      if (c == 0xED) hi = 0x9F;  // surrogates
    } else if (c >= 0xF0 && c <= 0xF4) {
      n = 3;
      if (c == 0xF0) lo = 0x90;  // overlong
      if (c == 0xF4) hi = 0x8F;  // above U+10FFFF
    } else {
      return i;
    }
    if (s.size() - i <= n) return i;
    for (size_t k = 1; k <= n; ++k) {
      const unsigned char d = static_cast<unsigned char>(s[i + k]);
      if (d < (k == 1 ? lo : 0x80) || d > (k == 1 ? hi : 0xBF)) return i;
    }
    i += n + 1;
  }
  return absl::string_view::npos;
}

// Parses a whole token as a double the way strtod would (leading '+', "inf"/"nan", hexadecimal
// floats), but locale-independent and without allocation on the common path. Non-finite results are
// returned as such; the caller decides.
std::optional<double> ParseDouble(absl::string_view s) {
  if (s.empty()) return std::nullopt;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  bool negative = false;
  if (*b == '+' || *b == '-') {
    negative = *b == '-';
    ++b;
    if (b == e || *b == '+' || *b == '-') return std::nullopt;
  }
  std::chars_format fmt = std::chars_format::general;
  if (e - b > 2 && b[0] == '0' && (b[1] == 'x' || b[1] == 'X')) {
    b += 2;
    fmt = std::chars_format::hex;
    if (*b == '+' || *b == '-') return std::nullopt;
  }
  double v = 0;
  const auto [ptr, ec] = std::from_chars(b, e, v, fmt);
  if (ptr != e) return std::nullopt;
  if (ec == std::errc::result_out_of_range) {
    // Overflow or underflow: strtod's answer (±HUGE_VAL or a tiny/zero value). Rare, so allocate.
    const std::string copy(s);
    char* end = nullptr;
    v = std::strtod(copy.c_str(), &end);
    return v;
  }
  if (ec != std::errc()) return std::nullopt;
  return negative ? -v : v;
}

// A whole token as a non-negative integer (optional leading '+').
std::optional<int64_t> ParseCount(absl::string_view s) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty() || s[0] < '0' || s[0] > '9') return std::nullopt;
  int64_t v = 0;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size()) return std::nullopt;
  return v;
}

std::optional<ChannelType> ParseChannel(absl::string_view s) {
  static constexpr ChannelType kAll[] = {ChannelType::kXposition, ChannelType::kYposition,
                                         ChannelType::kZposition, ChannelType::kXrotation,
                                         ChannelType::kYrotation, ChannelType::kZrotation};
  for (ChannelType c : kAll) {
    if (Equals(s, ChannelName(c))) return c;
  }
  return std::nullopt;
}

bool IsStructureKeyword(absl::string_view s) {
  return s == "{" || s == "}" || Equals(s, "JOINT") || Equals(s, "End") || Equals(s, "OFFSET") ||
         Equals(s, "CHANNELS") || Equals(s, "ROOT") || Equals(s, "MOTION");
}

// -------------------------------------------------------------------------------------------------
// Parser.

class Parser {
 public:
  Parser(absl::string_view text, const std::string& name, const BvhReadOptions& options)
      : tok_(text), name_(name), options_(options) {}

  absl::StatusOr<Motion> Parse() {
    FS_RETURN_IF_ERROR(ParseHierarchy());
    return ParseMotion();
  }

 private:
  struct OpenJoint {
    int index;
    int open_line;
    bool has_offset = false;
    bool has_channels = false;
    bool has_children = false;  // a JOINT or End Site was seen
  };

  absl::Status Error(int line, absl::string_view message,
                     absl::StatusCode code = absl::StatusCode::kInvalidArgument) const {
    return absl::Status(code, absl::StrCat(name_, ":", line, ": ", message));
  }
  absl::Status ErrorAtEnd(absl::string_view message) const {
    return Error(tok_.last_line(), absl::StrCat("unexpected end of file: ", message));
  }

  // The joint name after ROOT/JOINT: the remaining tokens of the keyword's line, up to '{'.
  absl::StatusOr<std::string> ReadName(const Token& keyword) {
    std::string name;
    while (true) {
      const Token& t = tok_.Peek();
      if (t.eof() || t.line != keyword.line || t.text == "{" || t.text == "}") break;
      if (!name.empty()) name += ' ';
      name.append(t.text.data(), t.text.size());
      tok_.Next();
    }
    if (name.empty()) {
      return Error(keyword.line, absl::StrCat(keyword.text, " without a joint name"));
    }
    // Names end up in JSON (reports, hand maps, the database), which holds UTF-8 only.
    if (const size_t bad = InvalidUtf8At(name); bad != absl::string_view::npos) {
      return Error(keyword.line, absl::StrCat("joint name ", Quote(name),
                                              " is not valid UTF-8 (byte ", bad, ")"));
    }
    if (const auto it = names_.find(name); it != names_.end()) {
      return Error(keyword.line, absl::StrCat("duplicate joint name ", Quote(name),
                                              " (first at line ", it->second, ")"));
    }
    return name;
  }

  absl::Status ExpectOpenBrace(absl::string_view what) {
    const Token t = tok_.Next();
    if (t.eof()) return ErrorAtEnd(absl::StrCat("expected '{' after ", what));
    if (t.text != "{") {
      return Error(t.line, absl::StrCat("expected '{' after ", what, ", found ", Quote(t.text)));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<Vec3> ReadOffset(const Token& keyword, absl::string_view owner) {
    Vec3 v;
    for (int k = 0; k < 3; ++k) {
      const Token t = tok_.Next();
      if (t.eof()) return ErrorAtEnd(absl::StrCat("OFFSET of ", owner, " needs 3 numbers"));
      const std::optional<double> d = ParseDouble(t.text);
      if (!d) {
        return Error(t.line, absl::StrCat("OFFSET of ", owner, " needs 3 numbers, found ",
                                          Quote(t.text), " (OFFSET at line ", keyword.line, ")"));
      }
      v[k] = *d * options_.unit_scale;
      if (!std::isfinite(*d) || !std::isfinite(v[k])) {
        return Error(t.line, absl::StrCat("OFFSET of ", owner, " is not finite: ", Quote(t.text)));
      }
    }
    return v;
  }

  absl::Status ReadChannels(const Token& keyword, Joint* joint) {
    const Token count_tok = tok_.Next();
    if (count_tok.eof()) return ErrorAtEnd("CHANNELS needs a count");
    const std::optional<int64_t> count = ParseCount(count_tok.text);
    if (!count) {
      return Error(count_tok.line, absl::StrCat("CHANNELS of joint ", Quote(joint->name),
                                                " needs a count, found ", Quote(count_tok.text)));
    }
    if (*count > 6) {
      return Error(count_tok.line,
                   absl::StrCat("CHANNELS ", *count, " of joint ", Quote(joint->name),
                                ": a joint has at most 6 distinct channels"));
    }
    const std::string declared =
        absl::StrCat("CHANNELS ", *count, " of joint ", Quote(joint->name));
    for (int64_t i = 0; i < *count; ++i) {
      const Token& t = tok_.Peek();
      if (t.eof()) return ErrorAtEnd(absl::StrCat(declared, " lists only ", i, " channel names"));
      const std::optional<ChannelType> c = ParseChannel(t.text);
      if (!c) {
        if (t.line != keyword.line || IsStructureKeyword(t.text)) {
          return Error(keyword.line, absl::StrCat(declared, " lists only ", i, " channel names"));
        }
        return Error(t.line, absl::StrCat("unknown channel name ", Quote(t.text), " in joint ",
                                          Quote(joint->name)));
      }
      for (ChannelType prev : joint->channels) {
        if (prev == *c) {
          return Error(t.line, absl::StrCat("channel ", ChannelName(*c), " repeated in joint ",
                                            Quote(joint->name)));
        }
      }
      joint->channels.push_back(*c);
      tok_.Next();
    }
    const Token& extra = tok_.Peek();
    if (!extra.eof() && ParseChannel(extra.text)) {
      return Error(extra.line, absl::StrCat(declared, " lists more channel names than declared"));
    }
    return absl::OkStatus();
  }

  absl::Status ParseHierarchy() {
    const Token first = tok_.Next();
    if (first.eof()) return Error(1, "empty file (expected HIERARCHY)");
    if (!Equals(first.text, "HIERARCHY")) {
      return Error(first.line, absl::StrCat("expected HIERARCHY, found ", Quote(first.text)));
    }
    std::vector<OpenJoint> stack;
    while (true) {
      const Token t = tok_.Next();
      if (stack.empty()) {
        if (t.eof()) {
          return ErrorAtEnd(joints_.empty() ? "expected ROOT" : "missing MOTION section");
        }
        if (Equals(t.text, "MOTION") && !joints_.empty()) return absl::OkStatus();
        if (!Equals(t.text, "ROOT")) {
          return Error(t.line,
                       absl::StrCat(joints_.empty() ? "expected ROOT" : "expected ROOT or MOTION",
                                    ", found ", Quote(t.text)));
        }
        FS_RETURN_IF_ERROR(AddJoint(t, -1, &stack));
        continue;
      }
      OpenJoint& top = stack.back();
      Joint& joint = joints_[top.index];
      if (t.eof()) {
        return ErrorAtEnd(absl::StrCat("missing '}' closing joint ", Quote(joint.name),
                                       " (opened at line ", top.open_line, ")"));
      }
      if (Equals(t.text, "OFFSET")) {
        if (top.has_offset) {
          return Error(t.line, absl::StrCat("second OFFSET in joint ", Quote(joint.name)));
        }
        if (top.has_children) {
          return Error(t.line, absl::StrCat("OFFSET of joint ", Quote(joint.name),
                                            " must come before its child joints"));
        }
        top.has_offset = true;
        FS_ASSIGN_OR_RETURN(joint.offset, ReadOffset(t, absl::StrCat("joint ", Quote(joint.name))));
      } else if (Equals(t.text, "CHANNELS")) {
        if (top.has_channels) {
          return Error(t.line, absl::StrCat("second CHANNELS in joint ", Quote(joint.name)));
        }
        if (top.has_children) {
          return Error(t.line, absl::StrCat("CHANNELS of joint ", Quote(joint.name),
                                            " must come before its child joints"));
        }
        top.has_channels = true;
        FS_RETURN_IF_ERROR(ReadChannels(t, &joint));
      } else if (Equals(t.text, "JOINT")) {
        top.has_children = true;
        FS_RETURN_IF_ERROR(AddJoint(t, top.index, &stack));  // invalidates `top` and `joint`
      } else if (Equals(t.text, "End")) {
        FS_RETURN_IF_ERROR(ReadEndSite(t, &top));
      } else if (t.text == "}") {
        if (!top.has_offset) {
          return Error(t.line, absl::StrCat("joint ", Quote(joint.name), " (opened at line ",
                                            top.open_line, ") has no OFFSET"));
        }
        stack.pop_back();
      } else {
        return Error(t.line,
                     absl::StrCat("unexpected ", Quote(t.text), " in joint ", Quote(joint.name)));
      }
    }
  }

  absl::Status AddJoint(const Token& keyword, int parent, std::vector<OpenJoint>* stack) {
    if (static_cast<int64_t>(joints_.size()) >= options_.max_joints) {
      return Error(
          keyword.line,
          absl::StrCat("more than ", options_.max_joints, " joints (BvhReadOptions.max_joints)"),
          absl::StatusCode::kResourceExhausted);
    }
    FS_ASSIGN_OR_RETURN(std::string name, ReadName(keyword));
    FS_RETURN_IF_ERROR(ExpectOpenBrace(absl::StrCat(keyword.text, " ", Quote(name))));
    names_.emplace(name, keyword.line);
    Joint j;
    j.name = std::move(name);
    j.parent = parent;
    joints_.push_back(std::move(j));
    stack->push_back(OpenJoint{static_cast<int>(joints_.size()) - 1, keyword.line});
    return absl::OkStatus();
  }

  absl::Status ReadEndSite(const Token& end, OpenJoint* top) {
    Joint& joint = joints_[top->index];
    const std::string owner = absl::StrCat("the End Site of joint ", Quote(joint.name));
    const Token site = tok_.Next();
    if (site.eof()) return ErrorAtEnd("expected 'Site' after 'End'");
    if (!Equals(site.text, "Site")) {
      return Error(site.line,
                   absl::StrCat("expected 'End Site', found 'End ", Quote(site.text), "'"));
    }
    if (joint.end_site) {
      return Error(end.line, absl::StrCat("second End Site in joint ", Quote(joint.name)));
    }
    top->has_children = true;
    FS_RETURN_IF_ERROR(ExpectOpenBrace(owner));
    const Token off = tok_.Next();
    if (off.eof()) return ErrorAtEnd(absl::StrCat("expected OFFSET in ", owner));
    if (!Equals(off.text, "OFFSET")) {
      return Error(off.line,
                   absl::StrCat("expected OFFSET in ", owner, ", found ", Quote(off.text)));
    }
    FS_ASSIGN_OR_RETURN(joint.end_site, ReadOffset(off, owner));
    const Token close = tok_.Next();
    if (close.eof()) {
      return ErrorAtEnd(
          absl::StrCat("missing '}' closing ", owner, " (opened at line ", end.line, ")"));
    }
    if (close.text != "}") {
      return Error(close.line,
                   absl::StrCat("expected '}' closing ", owner, ", found ", Quote(close.text)));
    }
    return absl::OkStatus();
  }

  // "Frames:" / "Frame Time:" with the value either glued to the colon or as the next token.
  absl::StatusOr<Token> ReadLabeledValue(absl::string_view label, absl::string_view what) {
    const Token t = tok_.Next();
    if (t.eof()) return ErrorAtEnd(absl::StrCat("missing '", what, "'"));
    if (t.text.size() < label.size() || !Equals(t.text.substr(0, label.size()), label)) {
      return Error(t.line, absl::StrCat("expected '", what, "', found ", Quote(t.text)));
    }
    if (t.text.size() > label.size()) return Token{t.text.substr(label.size()), t.line};
    const Token v = tok_.Next();
    if (v.eof()) return ErrorAtEnd(absl::StrCat("'", what, "' needs a value"));
    return v;
  }

  std::string ChannelLabel(int64_t column) const {
    for (const Joint& j : skeleton_.joints()) {
      const int64_t c = column - j.first_channel;
      if (c >= 0 && c < static_cast<int64_t>(j.channels.size())) {
        return absl::StrCat(j.name, ".", ChannelName(j.channels[c]));
      }
    }
    return absl::StrCat("#", column);
  }

  absl::StatusOr<Motion> ParseMotion() {
    // Frames
    FS_ASSIGN_OR_RETURN(const Token frames_tok, ReadLabeledValue("Frames:", "Frames:"));
    const std::optional<int64_t> frames = ParseCount(frames_tok.text);
    if (!frames) {
      return Error(frames_tok.line, absl::StrCat("Frames: needs a non-negative integer, found ",
                                                 Quote(frames_tok.text)));
    }
    if (*frames == 0) return Error(frames_tok.line, "Frames: 0 (an empty clip is refused)");
    if (*frames > options_.max_frames) {
      return Error(frames_tok.line,
                   absl::StrCat("Frames: ", *frames, " exceeds the limit of ", options_.max_frames,
                                " (BvhReadOptions.max_frames)"),
                   absl::StatusCode::kResourceExhausted);
    }
    // Frame Time
    {
      const Token t = tok_.Next();
      if (t.eof()) return ErrorAtEnd("missing 'Frame Time:'");
      if (!Equals(t.text, "Frame")) {
        return Error(t.line, absl::StrCat("expected 'Frame Time:', found ", Quote(t.text)));
      }
    }
    FS_ASSIGN_OR_RETURN(const Token time_tok, ReadLabeledValue("Time:", "Frame Time:"));
    const std::optional<double> frame_time = ParseDouble(time_tok.text);
    if (!frame_time) {
      return Error(time_tok.line,
                   absl::StrCat("Frame Time: needs a number, found ", Quote(time_tok.text)));
    }
    if (!std::isfinite(*frame_time) || *frame_time <= 0) {
      return Error(time_tok.line, absl::StrCat("Frame Time: must be finite and > 0 seconds, found ",
                                               Quote(time_tok.text)));
    }

    skeleton_ = Skeleton(std::move(joints_));
    const int64_t cols = skeleton_.num_channels();
    // Which columns are positions (scaled into metres).
    std::vector<unsigned char> is_position(cols, 0);
    for (const Joint& j : skeleton_.joints()) {
      for (size_t c = 0; c < j.channels.size(); ++c) {
        is_position[j.first_channel + c] = IsRotation(j.channels[c]) ? 0 : 1;
      }
    }
    const double scale = options_.unit_scale;
    const int64_t total = *frames * cols;
    // Every value takes at least two characters (a digit and a separator) but the last: when the
    // text cannot hold them all, do not allocate; the scan below reports the short frame.
    const bool fits = total <= static_cast<int64_t>(tok_.remaining() / 2 + 1);
    Motion::ChannelMatrix values;
    if (fits) values.resize(*frames, cols);
    double scratch = 0;

    for (int64_t f = 0; f < *frames; ++f) {
      for (int64_t c = 0; c < cols; ++c) {
        const Token t = tok_.Next();
        if (t.eof()) {
          return Error(tok_.last_line(),
                       absl::StrCat("unexpected end of file: frame ", f, " of ", *frames, " has ",
                                    c, " of ", cols, " values (", f, " complete frames)"));
        }
        const std::optional<double> d = ParseDouble(t.text);
        if (!d) {
          return Error(t.line, absl::StrCat("frame ", f, ", channel ", ChannelLabel(c), ": ",
                                            Quote(t.text), " is not a number"));
        }
        double v = *d;
        if (is_position[c]) v *= scale;
        if (!std::isfinite(*d) || !std::isfinite(v)) {
          return Error(t.line, absl::StrCat("frame ", f, ", channel ", ChannelLabel(c), ": value ",
                                            Quote(t.text), " is not finite"));
        }
        (fits ? values(f, c) : scratch) = v;
      }
    }
    const Token extra = tok_.Next();
    if (!extra.eof()) {
      return Error(extra.line,
                   absl::StrCat("unexpected ", Quote(extra.text), " after the last frame (",
                                *frames, " frames × ", cols, " channels already read)"));
    }
    Motion motion(std::move(skeleton_), *frame_time, std::move(values));
    motion.set_source_unit_scale(scale);
    return motion;
  }

  Tokenizer tok_;
  const std::string& name_;
  const BvhReadOptions& options_;
  std::vector<Joint> joints_;
  std::unordered_map<std::string, int> names_;  // joint name -> line
  Skeleton skeleton_;
};

// -------------------------------------------------------------------------------------------------
// Writer.

// Appends the shortest decimal (up to 17 significant digits) of stored / scale that reads back,
// after multiplying by `scale` as the reader does, to exactly `stored`.
void AppendNumber(double stored, double scale, std::string* out) {
  char buf[64];
  if (scale == 1.0) {  // shortest round trip
    out->append(buf, std::to_chars(buf, buf + sizeof(buf), stored).ptr);
    return;
  }
  const double file_value = stored / scale;
  std::to_chars_result r{};
  for (int precision = 1; precision <= 17; ++precision) {
    r = std::to_chars(buf, buf + sizeof(buf), file_value, std::chars_format::general, precision);
    if (precision == 17) break;
    double back = 0;
    std::from_chars(buf, r.ptr, back);
    if (back * scale == stored) break;
  }
  out->append(buf, r.ptr);
}

void AppendVec(const Vec3& v, double scale, std::string* out) {
  for (int k = 0; k < 3; ++k) {
    out->push_back(' ');
    AppendNumber(v[k], scale, out);
  }
}

// Joint indices in depth-first order (the order a BVH file lists them and their channels).
std::vector<int> DepthFirstOrder(const Skeleton& skeleton) {
  std::vector<int> order;
  order.reserve(skeleton.num_joints());
  std::vector<int> stack;
  for (int r = skeleton.num_joints() - 1; r >= 0; --r) {
    if (skeleton.joint(r).parent < 0) stack.push_back(r);
  }
  while (!stack.empty()) {
    const int j = stack.back();
    stack.pop_back();
    order.push_back(j);
    const std::vector<int>& ch = skeleton.children(j);
    for (auto it = ch.rbegin(); it != ch.rend(); ++it) stack.push_back(*it);
  }
  return order;
}

bool IsWritableName(absl::string_view s) {
  if (s.empty() || s.front() == ' ' || s.back() == ' ') return false;
  for (size_t i = 0; i < s.size(); ++i) {
    const unsigned char c = s[i];
    if (c < 0x20 || c == 0x7f || c == '{' || c == '}') return false;
    if (c == ' ' && s[i + 1] == ' ') return false;
  }
  return true;
}

absl::Status CheckWritable(const Motion& motion) {
  const Skeleton& sk = motion.skeleton();
  if (sk.num_joints() == 0) return absl::InvalidArgumentError("the skeleton has no joints");
  if (motion.num_frames() == 0) {
    return absl::InvalidArgumentError("the clip has no frames (BVH readers refuse Frames: 0)");
  }
  if (!std::isfinite(motion.frame_time()) || motion.frame_time() <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("Frame Time must be finite and > 0 seconds, got ", motion.frame_time()));
  }
  const double s = motion.source_unit_scale();
  if (!std::isfinite(s) || s <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("source_unit_scale must be finite and > 0, got ", s));
  }
  if (motion.channels().cols() != sk.num_channels()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the channel matrix has ", motion.channels().cols(), " columns, the skeleton ",
                     sk.num_channels(), " channels"));
  }
  for (int i = 0; i < sk.num_joints(); ++i) {
    const Joint& j = sk.joint(i);
    if (!IsWritableName(j.name)) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint ", i, " has a name BVH cannot hold: ", Quote(j.name)));
    }
    if (j.parent < -1 || j.parent >= i) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint ", Quote(j.name), " has parent ", j.parent, " (must precede it)"));
    }
    if (sk.Find(j.name) != i) {
      return absl::InvalidArgumentError(absl::StrCat("duplicate joint name ", Quote(j.name)));
    }
    for (size_t a = 0; a < j.channels.size(); ++a) {
      for (size_t b = 0; b < a; ++b) {
        if (j.channels[a] == j.channels[b]) {
          return absl::InvalidArgumentError(absl::StrCat("channel ", ChannelName(j.channels[a]),
                                                         " repeated in joint ", Quote(j.name)));
        }
      }
    }
    if (!AllFinite(j.offset / s) || (j.end_site && !AllFinite(*j.end_site / s))) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint ", Quote(j.name), " has a non-finite offset"));
    }
  }
  const Motion::ChannelMatrix& m = motion.channels();
  for (Eigen::Index f = 0; f < m.rows(); ++f) {
    for (const Joint& j : sk.joints()) {
      for (size_t c = 0; c < j.channels.size(); ++c) {
        const double v = m(f, j.first_channel + c);
        if (!std::isfinite(v) || (!IsRotation(j.channels[c]) && !std::isfinite(v / s))) {
          return absl::InvalidArgumentError(absl::StrCat("frame ", f, ", channel ", j.name, ".",
                                                         ChannelName(j.channels[c]),
                                                         " is not finite"));
        }
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Motion> ParseBvh(std::string_view text, const std::string& name,
                                const BvhReadOptions& options) {
  FS_RETURN_IF_ERROR(WithContext(options.Validate(), name));
  return Parser(absl::string_view(text.data(), text.size()), name, options).Parse();
}

absl::StatusOr<Motion> ReadBvh(const std::string& path, const BvhReadOptions& options) {
  FS_RETURN_IF_ERROR(WithContext(options.Validate(), path));
  FS_ASSIGN_OR_RETURN(const std::string text,
                      ReadTextFile(path, static_cast<size_t>(options.max_file_bytes)));
  return ParseBvh(text, path, options);
}

std::string FormatBvh(const Motion& motion) {
  const Skeleton& sk = motion.skeleton();
  double scale = motion.source_unit_scale();
  if (!std::isfinite(scale) || scale <= 0) scale = 1.0;
  const std::vector<int> order = DepthFirstOrder(sk);
  const Motion::ChannelMatrix& m = motion.channels();

  std::string out;
  out.reserve(static_cast<size_t>(m.size()) * 12 + static_cast<size_t>(sk.num_joints()) * 160 +
              256);
  out += "HIERARCHY\n";
  // Depth of each joint, to indent and to close braces when the depth-first walk goes back up.
  std::vector<int> depth(sk.num_joints(), 0);
  std::vector<int> open;  // joints whose '}' is pending
  auto close_to = [&](int d) {
    while (static_cast<int>(open.size()) > d) {
      const int j = open.back();
      open.pop_back();
      const std::string indent(depth[j], '\t');
      if (const auto& es = sk.joint(j).end_site) {
        absl::StrAppend(&out, indent, "\tEnd Site\n", indent, "\t{\n", indent, "\t\tOFFSET");
        AppendVec(*es, scale, &out);
        absl::StrAppend(&out, "\n", indent, "\t}\n");
      }
      absl::StrAppend(&out, indent, "}\n");
    }
  };
  for (int j : order) {
    const Joint& joint = sk.joint(j);
    depth[j] = joint.parent < 0 ? 0 : depth[joint.parent] + 1;
    close_to(depth[j]);
    const std::string indent(depth[j], '\t');
    absl::StrAppend(&out, indent, joint.parent < 0 ? "ROOT " : "JOINT ", joint.name, "\n", indent,
                    "{\n", indent, "\tOFFSET");
    AppendVec(joint.offset, scale, &out);
    absl::StrAppend(&out, "\n", indent, "\tCHANNELS ", joint.channels.size());
    for (ChannelType c : joint.channels) absl::StrAppend(&out, " ", ChannelName(c));
    out += '\n';
    open.push_back(j);
  }
  close_to(0);

  absl::StrAppend(&out, "MOTION\nFrames: ", m.rows(), "\nFrame Time: ");
  AppendNumber(motion.frame_time(), 1.0, &out);
  out += '\n';
  for (Eigen::Index f = 0; f < m.rows(); ++f) {
    bool first = true;
    for (int j : order) {
      const Joint& joint = sk.joint(j);
      for (size_t c = 0; c < joint.channels.size(); ++c) {
        const Eigen::Index col = joint.first_channel + static_cast<Eigen::Index>(c);
        if (col >= m.cols())
          continue;  // precondition violated: skip rather than read out of bounds
        if (!first) out += ' ';
        first = false;
        AppendNumber(m(f, col), IsRotation(joint.channels[c]) ? 1.0 : scale, &out);
      }
    }
    out += '\n';
  }
  return out;
}

absl::Status WriteBvh(const Motion& motion, const std::string& path) {
  FS_RETURN_IF_ERROR(WithContext(CheckWritable(motion), absl::StrCat(path, ": cannot write BVH")));
  return WriteFileAtomically(path, FormatBvh(motion));
}

}  // namespace fingersynth
