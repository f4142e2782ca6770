// BVH reader and writer; see bvh.h. The reader works on the whole text in memory: a small
// tokenizer for the hierarchy, then one pass over the frame lines with std::from_chars.
#include "io/bvh.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "core/atomic_file.h"
#include "core/error.h"

namespace ap {

namespace {

constexpr const char* kChannelNames[6] = {"Xposition", "Yposition", "Zposition",
                                          "Xrotation", "Yrotation", "Zrotation"};

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
bool IsSpaceOrNewline(char c) { return c == '\n' || IsSpace(c); }

char Lower(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }

bool EqualsCI(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (Lower(a[i]) != Lower(b[i])) return false;
  return true;
}

// A token for an error message: quoted, at most 40 characters, non-printables escaped.
std::string Quote(std::string_view s) { return "'" + Printable(s) + "'"; }

// Plain decimals ("-12.3456") with at most 15 significant digits and 22 decimals: the mantissa
// and the power of ten are exact doubles, so one division rounds correctly (Clinger's fast
// path) and the result equals from_chars'. Parses the longest such prefix of [b, e) and
// returns its end, or null when there is none or it is too long ("use from_chars").
const char* FastDecimalPrefix(const char* b, const char* e, double* out) {
  static constexpr double kPow10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                        1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                        1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
  const char* p = b;
  const bool neg = p < e && *p == '-';
  if (neg) ++p;
  std::uint64_t m = 0;
  int significant = 0, decimals = 0;
  bool any = false;
  for (; p < e && *p >= '0' && *p <= '9'; ++p) {
    m = m * 10 + static_cast<unsigned>(*p - '0');
    if (m != 0 && ++significant > 15) return nullptr;
    any = true;
  }
  if (p < e && *p == '.') {
    for (++p; p < e && *p >= '0' && *p <= '9'; ++p) {
      m = m * 10 + static_cast<unsigned>(*p - '0');
      if (m != 0 && ++significant > 15) return nullptr;
      if (++decimals > 22) return nullptr;
      any = true;
    }
  }
  if (!any) return nullptr;
  const double v = static_cast<double>(m) / kPow10[decimals];
  *out = neg ? -v : v;
  return p;
}

// Parses a whole token as a finite double ("+1", ".5", "1e-05"); false otherwise.
bool ParseDouble(const char* b, const char* e, double* out) {
  if (FastDecimalPrefix(b, e, out) == e) return true;
  if (b < e && *b == '+') {
    ++b;
    if (b < e && (*b == '-' || *b == '+')) return false;
  }
  if (b == e) return false;
  const auto r = std::from_chars(b, e, *out, std::chars_format::general);
  return r.ec == std::errc() && r.ptr == e && std::isfinite(*out);
}

bool ParseDouble(std::string_view tok, double* out) {
  return ParseDouble(tok.data(), tok.data() + tok.size(), out);
}

bool ParseCount(std::string_view tok, std::uint64_t* out) {
  if (tok.empty()) return false;
  const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), *out);
  return r.ec == std::errc() && r.ptr == tok.data() + tok.size();
}

// Elementary rotation about axis 0/1/2 (same as Eigen::AngleAxis about the unit axis).
Mat3 AxisRot(int axis, double rad) {
  const double c = std::cos(rad), s = std::sin(rad);
  Mat3 R;
  switch (axis) {
    case 0:
      R << 1, 0, 0, 0, c, -s, 0, s, c;
      break;
    case 1:
      R << c, 0, s, 0, 1, 0, -s, 0, c;
      break;
    default:
      R << c, -s, 0, s, c, 0, 0, 0, 1;
      break;
  }
  return R;
}

// Degrees to radians; huge angles (1e308 degrees) are first reduced modulo 360 (exact), so
// the result and its sine and cosine stay finite.
double AngleRad(double deg) {
  if (!(std::abs(deg) <= 1e9)) deg = std::fmod(deg, 360.0);
  return Deg2Rad(deg);
}

// Where a joint's channels sit in a frame line.
struct JointPlan {
  int num_pos = 0, num_rot = 0;
  int pos_axis[3] = {0, 0, 0}, rot_axis[3] = {0, 0, 0};
  std::size_t pos_index[3] = {0, 0, 0}, rot_index[3] = {0, 0, 0};
};

class Parser {
 public:
  Parser(std::string_view text, const std::string& source, const BvhReadOptions& options)
      : p_(text.data()), end_(text.data() + text.size()), source_(source), options_(options) {}

  BvhFile Parse() {
    if (!(std::isfinite(options_.scale) && options_.scale > 0))
      throw Error(source_ + ": BvhReadOptions::scale must be a positive finite number");
    if (!(std::isfinite(options_.fps_override) && options_.fps_override >= 0 &&
          (options_.fps_override == 0 || (options_.fps_override >= 1.0 / kBvhMaxFrameTime &&
                                          options_.fps_override <= 1.0 / kBvhMinFrameTime))))
      throw Error(source_ + ": the frame rate override must be 0 (use the header) or within " +
                  "[1/60, 1e5] Hz");
    // A UTF-8 byte order mark is allowed before HIERARCHY.
    if (end_ - p_ >= 3 && std::memcmp(p_, "\xEF\xBB\xBF", 3) == 0) p_ += 3;
    ParseHierarchy();
    ParseMotionHeader();
    ParseFrames();
    return std::move(bvh_);
  }

 private:
  [[noreturn]] void Fail(int line, const std::string& what) const {
    throw Error(source_ + ":" + std::to_string(line) + ": " + what);
  }

  // Skips spaces and newlines, counting lines.
  void SkipSpace() {
    while (p_ < end_) {
      const char c = *p_;
      if (c == '\n') {
        ++line_;
      } else if (!IsSpace(c)) {
        break;
      }
      ++p_;
    }
  }

  // The next token ("{" and "}" always stand alone); empty at the end of the text.
  // tok_line_ is its line.
  std::string_view Next() {
    SkipSpace();
    tok_line_ = line_;
    if (p_ == end_) return {};
    const char* s = p_;
    if (*p_ == '{' || *p_ == '}') {
      ++p_;
      return {s, 1};
    }
    while (p_ < end_ && !IsSpaceOrNewline(*p_) && *p_ != '{' && *p_ != '}') ++p_;
    return {s, static_cast<std::size_t>(p_ - s)};
  }

  // Whether another token follows on the current line.
  bool MoreOnLine() const {
    const char* q = p_;
    while (q < end_ && IsSpace(*q)) ++q;
    return q < end_ && *q != '\n';
  }

  // The next token, which must exist; `what` says what was expected.
  std::string_view Need(const char* what) {
    std::string_view t = Next();
    if (t.empty()) Fail(line_, std::string("unexpected end of file, expected ") + what);
    return t;
  }

  void Expect(std::string_view word, const char* context) {
    std::string_view t = Need(std::string(word).c_str());
    if (!EqualsCI(t, word))
      Fail(tok_line_, "expected '" + std::string(word) + "' " + context + ", got " + Quote(t));
  }

  double NeedNumber(const char* what) {
    std::string_view t = Need(what);
    double v = 0;
    if (!ParseDouble(t, &v)) Fail(tok_line_, std::string("bad number ") + Quote(t) + " in " + what);
    return v;
  }

  Vec3 NeedOffset(const std::string& owner) {
    const std::string what = "the OFFSET of " + owner;
    Vec3 v;
    for (int i = 0; i < 3; ++i) {
      const double raw = NeedNumber(what.c_str());
      if (!(std::abs(raw) <= kBvhMaxCoordinate))
        Fail(tok_line_, what + " is beyond the limit of 1e7 units");
      v[i] = raw * options_.scale;
      if (!std::isfinite(v[i])) Fail(tok_line_, what + " overflows when scaled");
    }
    return v;
  }

  // After ROOT / JOINT: the name (every token up to '{' on this line) and the '{'.
  void JointHeader(int parent, const char* keyword) {
    const int line = tok_line_;
    std::string name;
    while (MoreOnLine()) {
      const char* save = p_;
      const int save_line = line_;
      std::string_view t = Next();
      if (t == "{") {
        p_ = save;
        line_ = save_line;
        break;
      }
      if (t == "}") Fail(tok_line_, std::string("unexpected '}' in the name of a ") + keyword);
      if (!name.empty()) name += ' ';
      name.append(t.data(), t.size());
    }
    if (name.empty()) Fail(line, std::string(keyword) + " without a name");
    std::string_view brace = Next();
    if (brace != "{") {
      if (brace.empty())
        Fail(line_,
             "unexpected end of file, expected '{' after " + std::string(keyword) + " " + name);
      Fail(tok_line_,
           "expected '{' after " + std::string(keyword) + " " + name + ", got " + Quote(brace));
    }
    Skeleton& s = bvh_.motion.skeleton;
    if (s.size() >= kBvhMaxJoints)
      Fail(line, "more than " + std::to_string(kBvhMaxJoints) + " joints (the limit)");
    if (open_.size() >= static_cast<std::size_t>(kBvhMaxDepth))
      Fail(line, "joints nested more than " + std::to_string(kBvhMaxDepth) + " deep (the limit)");
    s.names.push_back(std::move(name));
    s.parents.push_back(parent);
    s.offsets.push_back(Vec3::Zero());
    bvh_.joints.emplace_back();
    open_.push_back({static_cast<int>(s.names.size()) - 1, line, false, false});
  }

  void Channels(int joint) {
    const std::string& name = bvh_.motion.skeleton.names[joint];
    std::string_view t = Need("the channel count");
    std::uint64_t n = 0;
    if (!ParseCount(t, &n)) Fail(tok_line_, "bad channel count " + Quote(t) + " for " + name);
    if (n > 6)
      Fail(tok_line_, "joint " + name + " has " + std::string(t) +
                          " channels; at most 6 are supported (X/Y/Z position and rotation, "
                          "each once)");
    std::vector<BvhChannel>& channels = bvh_.joints[joint].channels;
    for (std::uint64_t i = 0; i < n; ++i) {
      std::string_view c = Need("a channel name");
      int k = 0;
      while (k < 6 && !EqualsCI(c, kChannelNames[k])) ++k;
      if (k == 6)
        Fail(tok_line_, "unknown channel " + Quote(c) + " for joint " + name +
                            " (expected Xposition, Yposition, Zposition, Xrotation, Yrotation "
                            "or Zrotation)");
      const BvhChannel ch = static_cast<BvhChannel>(k);
      if (std::find(channels.begin(), channels.end(), ch) != channels.end())
        Fail(tok_line_,
             "channel " + std::string(kChannelNames[k]) + " listed twice for joint " + name);
      channels.push_back(ch);
    }
  }

  void EndSite(int joint) {
    const int line = tok_line_;
    const std::string& name = bvh_.motion.skeleton.names[joint];
    std::string_view t = Need("'Site' after 'End'");
    if (!EqualsCI(t, "Site")) Fail(tok_line_, "expected 'Site' after 'End', got " + Quote(t));
    BvhJoint& bj = bvh_.joints[joint];
    if (bj.has_end_site) Fail(line, "joint " + name + " has a second End Site");
    Expect("{", "after End Site");
    Expect("OFFSET", "in End Site");
    bj.end_site = NeedOffset("the End Site of " + name);
    bj.has_end_site = true;
    t = Next();
    if (t != "}") {
      if (t.empty())
        Fail(line_, "unexpected end of file: missing '}' for the End Site of " + name +
                        " opened at line " + std::to_string(line));
      Fail(tok_line_, "expected '}' to close the End Site of " + name + ", got " + Quote(t) +
                          " (missing brace?)");
    }
  }

  void ParseHierarchy() {
    Expect("HIERARCHY", "at the start of a BVH file");
    Expect("ROOT", "after HIERARCHY");
    JointHeader(-1, "ROOT");
    while (!open_.empty()) {
      Open& o = open_.back();
      const int j = o.joint;
      std::string_view t = Next();
      if (t.empty())
        Fail(line_, "unexpected end of file: missing '}' for joint " +
                        bvh_.motion.skeleton.names[j] + " opened at line " +
                        std::to_string(o.line));
      if (EqualsCI(t, "OFFSET")) {
        if (o.has_offset)
          Fail(tok_line_, "joint " + bvh_.motion.skeleton.names[j] + " has a second OFFSET");
        o.has_offset = true;
        const Vec3 v = NeedOffset(bvh_.motion.skeleton.names[j]);
        bvh_.motion.skeleton.offsets[j] = v;
      } else if (EqualsCI(t, "CHANNELS")) {
        if (o.has_channels)
          Fail(tok_line_, "joint " + bvh_.motion.skeleton.names[j] + " has a second CHANNELS");
        o.has_channels = true;
        Channels(j);
      } else if (EqualsCI(t, "JOINT")) {
        CheckComplete(o);
        JointHeader(j, "JOINT");
      } else if (EqualsCI(t, "End")) {
        CheckComplete(o);
        EndSite(j);
      } else if (t == "}") {
        CheckComplete(o);
        open_.pop_back();
      } else if (EqualsCI(t, "ROOT")) {
        Fail(tok_line_,
             "ROOT inside joint " + bvh_.motion.skeleton.names[j] + " (missing '}' before it?)");
      } else if (EqualsCI(t, "MOTION")) {
        Fail(tok_line_, "MOTION before joint " + bvh_.motion.skeleton.names[j] +
                            " (opened at line " + std::to_string(o.line) +
                            ") was closed: missing '}'");
      } else {
        Fail(tok_line_, "unexpected " + Quote(t) + " in joint " + bvh_.motion.skeleton.names[j] +
                            " (expected OFFSET, CHANNELS, JOINT, End Site or '}')");
      }
    }
    std::string_view t = Next();
    if (t.empty()) Fail(line_, "unexpected end of file, expected MOTION after the hierarchy");
    if (EqualsCI(t, "ROOT"))
      Fail(tok_line_, "a second ROOT: only one skeleton per file is supported");
    if (t == "}") Fail(tok_line_, "unbalanced '}' after the hierarchy");
    if (!EqualsCI(t, "MOTION"))
      Fail(tok_line_, "expected MOTION after the hierarchy, got " + Quote(t));
  }

  struct Open {
    int joint;
    int line;
    bool has_offset, has_channels;
  };

  // Before a child, an End Site or '}': the joint's OFFSET and CHANNELS must have come.
  void CheckComplete(const Open& o) const {
    const std::string& name = bvh_.motion.skeleton.names[o.joint];
    if (!o.has_offset) Fail(tok_line_, "joint " + name + " has no OFFSET");
    if (!o.has_channels) Fail(tok_line_, "joint " + name + " has no CHANNELS");
  }

  // Consumes a label such as "Frames:" however it is split into tokens ("Frames:", "Frames :",
  // "Frames:90") and returns the value token.
  std::string_view LabeledValue(std::string_view label, const char* pretty) {
    std::size_t matched = 0;  // characters of label matched (label has no spaces)
    int line = -1;
    while (matched < label.size()) {
      std::string_view t = Next();
      if (t.empty()) Fail(line_, std::string("unexpected end of file, expected '") + pretty + "'");
      if (line < 0) line = tok_line_;
      std::size_t k = 0;
      while (k < t.size() && matched < label.size() && Lower(t[k]) == Lower(label[matched])) {
        ++k;
        ++matched;
      }
      if (k == 0 || (k < t.size() && matched < label.size()))
        Fail(tok_line_, std::string("expected '") + pretty + "', got " + Quote(t));
      if (k < t.size()) {
        tok_line_ = line;
        return t.substr(k);
      }
    }
    std::string_view v = Next();
    if (v.empty())
      Fail(line_, std::string("unexpected end of file, expected a value after '") + pretty + "'");
    return v;
  }

  void ParseMotionHeader() {
    std::string_view t = LabeledValue("frames:", "Frames:");
    if (!ParseCount(t, &num_frames_)) Fail(tok_line_, "bad frame count " + Quote(t));
    frames_line_ = tok_line_;
    t = LabeledValue("frametime:", "Frame Time:");
    double ft = 0;
    if (!ParseDouble(t, &ft)) Fail(tok_line_, "bad Frame Time " + Quote(t));
    if (!(ft > 0) && options_.fps_override <= 0)
      Fail(tok_line_,
           "Frame Time must be positive, got " + Quote(t) + " (or give a frame rate override)");
    if (options_.fps_override <= 0 && !(ft >= kBvhMinFrameTime && ft <= kBvhMaxFrameTime))
      Fail(tok_line_, "Frame Time " + Quote(t) + " s is outside [1e-05, 60] s");
    if (MoreOnLine()) {
      std::string_view extra = Next();
      Fail(tok_line_, "unexpected " + Quote(extra) + " after the Frame Time");
    }
    bvh_.header_frame_time = ft;
    bvh_.motion.fps = options_.fps_override > 0 ? options_.fps_override : 1.0 / ft;
    if (!std::isfinite(bvh_.motion.fps))
      Fail(tok_line_, "Frame Time " + Quote(t) + " is too small");
  }

  void ParseFrames() {
    const std::size_t J = bvh_.joints.size();
    std::vector<JointPlan> plan(J);
    std::size_t C = 0;
    for (std::size_t j = 0; j < J; ++j) {
      for (BvhChannel ch : bvh_.joints[j].channels) {
        JointPlan& jp = plan[j];
        if (IsPositionChannel(ch)) {
          jp.pos_axis[jp.num_pos] = ChannelAxis(ch);
          jp.pos_index[jp.num_pos++] = C;
        } else {
          jp.rot_axis[jp.num_rot] = ChannelAxis(ch);
          jp.rot_index[jp.num_rot++] = C;
        }
        ++C;
      }
    }
    const std::size_t remaining = static_cast<std::size_t>(end_ - p_);
    if (num_frames_ > 0) {
      if (C == 0)
        Fail(frames_line_, "the hierarchy has no channels, so there can be no frames (Frames: " +
                               std::to_string(num_frames_) + ")");
      // Every value takes at least two characters (a digit and a separator).
      const std::uint64_t room = remaining / (2 * C) + 1;
      if (num_frames_ > room)
        Fail(frames_line_, "Frames: " + std::to_string(num_frames_) +
                               " but the rest of the file can hold at most " +
                               std::to_string(room) + " frames (truncated file?)");
    }
    if (num_frames_ > 0 && num_frames_ * J > kBvhMaxJointFramesPerByte * remaining + 100000)
      Fail(frames_line_, "Frames: " + std::to_string(num_frames_) + " of " + std::to_string(J) +
                             " joints would take far more memory than a file of this size " +
                             "can describe (most joints have no channels?)");
    const std::size_t N = static_cast<std::size_t>(num_frames_);
    Motion& m = bvh_.motion;
    m.num_frames = N;
    m.rotations.resize(N * J);
    m.translations.resize(N * J);
    const std::vector<Vec3>& offsets = m.skeleton.offsets;
    const double scale = options_.scale;
    std::vector<double> v(C);
    std::size_t f = 0;
    while (f < N) {
      if (p_ >= end_)
        Fail(line_, "unexpected end of file: Frames: " + std::to_string(N) + " but only " +
                        std::to_string(f) + " frame lines");
      const char* eol = static_cast<const char*>(std::memchr(p_, '\n', end_ - p_));
      if (!eol) eol = end_;
      const char* q = p_;
      std::size_t k = 0;
      while (true) {
        while (q < eol && IsSpace(*q)) ++q;
        if (q == eol) break;
        if (k == C) {  // too many: count them all for the message
          std::size_t total = k;
          while (q < eol) {
            while (q < eol && !IsSpace(*q)) ++q;
            ++total;
            while (q < eol && IsSpace(*q)) ++q;
          }
          Fail(line_, "frame " + std::to_string(f + 1) + " has " + std::to_string(total) +
                          " values, expected " + std::to_string(C));
        }
        const char* e = FastDecimalPrefix(q, eol, &v[k]);
        if (!e || (e < eol && !IsSpace(*e))) {  // not a plain decimal: the general parser
          e = q;
          while (e < eol && !IsSpace(*e)) ++e;
          if (!ParseDouble(q, e, &v[k]))
            Fail(line_, "bad number " + Quote(std::string_view(q, e - q)) + " in frame " +
                            std::to_string(f + 1) + ", value " + std::to_string(k + 1));
        }
        ++k;
        q = e;
      }
      if (k != 0) {
        if (k != C)
          Fail(line_, "frame " + std::to_string(f + 1) + " has " + std::to_string(k) +
                          " values, expected " + std::to_string(C));
        Mat3* R = &m.rotations[f * J];
        Vec3* T = &m.translations[f * J];
        for (std::size_t j = 0; j < J; ++j) {
          const JointPlan& jp = plan[j];
          Vec3 t = offsets[j];
          for (int i = 0; i < jp.num_pos; ++i) {
            const double raw = v[jp.pos_index[i]];
            if (!(std::abs(raw) <= kBvhMaxCoordinate))
              Fail(line_, "frame " + std::to_string(f + 1) + ": a position of joint " +
                              m.skeleton.names[j] + " is beyond the limit of 1e7 units");
            t[jp.pos_axis[i]] = raw * scale;
          }
          if (scale > 1 && !t.allFinite())
            Fail(line_, "frame " + std::to_string(f + 1) + ": a position of joint " +
                            m.skeleton.names[j] + " overflows when scaled");
          T[j] = t;
          if (jp.num_rot == 0) {
            R[j].setIdentity();
          } else {
            Mat3 r = AxisRot(jp.rot_axis[0], AngleRad(v[jp.rot_index[0]]));
            for (int i = 1; i < jp.num_rot; ++i)
              r = r * AxisRot(jp.rot_axis[i], AngleRad(v[jp.rot_index[i]]));
            R[j] = r;
          }
        }
        ++f;
      }
      if (eol < end_) {
        p_ = eol + 1;
        ++line_;
      } else {
        p_ = end_;
      }
    }
    SkipSpace();
    if (p_ < end_)
      Fail(line_, "more frame lines than 'Frames: " + std::to_string(N) + "' (line " +
                      std::to_string(frames_line_) + ")");
  }

  const char* p_;
  const char* end_;
  const std::string& source_;
  const BvhReadOptions& options_;
  int line_ = 1;
  int tok_line_ = 1;
  int frames_line_ = 1;
  std::uint64_t num_frames_ = 0;
  std::vector<Open> open_;
  BvhFile bvh_;
};

// ---- writer ----

class Writer {
 public:
  Writer(const Motion& m, const BvhWriteOptions& o) : m_(m), o_(o) {
    precision_ = std::clamp(o.precision, 1, 17);
    const std::string err = m.skeleton.Validate();
    if (!err.empty()) throw Error("cannot write BVH: " + err);
    const std::size_t n = m.num_frames * m.skeleton.names.size();
    if (m.rotations.size() != n || m.translations.size() != n)
      throw Error("cannot write BVH: motion has " + std::to_string(m.rotations.size()) +
                  " rotations and " + std::to_string(m.translations.size()) +
                  " translations, expected frames x joints = " + std::to_string(n));
    if (!(std::isfinite(o.scale) && o.scale > 0))
      throw Error("cannot write BVH: BvhWriteOptions::scale must be positive");
    frame_time_ = o.frame_time > 0 ? o.frame_time : (m.fps > 0 ? 1.0 / m.fps : 0.0);
    if (!(frame_time_ > 0) || !std::isfinite(frame_time_))
      throw Error("cannot write BVH: the motion has no frame rate (fps " + Num(m.fps, 6) +
                  ") and no frame time was given");
    for (const std::string& name : m.skeleton.names) {
      if (name.empty()) throw Error("cannot write BVH: a joint has an empty name");
      for (char c : name)
        if (c == '\n' || c == '{' || c == '}' || c == '\r')
          throw Error("cannot write BVH: joint name " + Quote(name) +
                      " contains a newline or brace");
    }
  }

  // The whole file: the hierarchy, the MOTION header and every frame of the motion.
  std::string Format(const std::vector<BvhJoint>& joints) {
    std::string out;
    out.reserve(static_cast<std::size_t>(m_.skeleton.size()) * 200 +
                m_.num_frames * 12 * m_.skeleton.size() * 6 + 256);
    out += Hierarchy(joints);
    out += MotionHeader(m_.num_frames);
    const std::size_t Js = static_cast<std::size_t>(m_.skeleton.size());
    for (std::size_t f = 0; f < m_.num_frames; ++f)
      AppendFrame(&m_.rotations[f * Js], &m_.translations[f * Js], f, out);
    return out;
  }

  // "HIERARCHY" and the joints; plans the frame lines of this layout for AppendFrame.
  std::string Hierarchy(const std::vector<BvhJoint>& joints) {
    const Skeleton& s = m_.skeleton;
    const int J = s.size();
    std::vector<std::vector<int>> children(J);
    std::vector<int> depth(J, 0);
    for (int j = 1; j < J; ++j) {
      children[s.parents[j]].push_back(j);
      depth[j] = depth[s.parents[j]] + 1;
    }
    std::string out = "HIERARCHY\n";
    order_.clear();  // joints in file (depth-first) order
    order_.reserve(J);
    struct Item {
      int joint;
      bool close;
    };
    std::vector<Item> stack = {{0, false}};
    while (!stack.empty()) {
      const Item it = stack.back();
      stack.pop_back();
      const int j = it.joint;
      const std::string ind(depth[j], '\t');
      if (!it.close) {
        order_.push_back(j);
        out += ind;
        out += j == 0 ? "ROOT " : "JOINT ";
        out += s.names[j];
        out += "\n" + ind + "{\n" + ind + "\tOFFSET ";
        AppendVec(out, s.offsets[j] * o_.scale);
        out += "\n" + ind + "\tCHANNELS " + std::to_string(joints[j].channels.size());
        for (BvhChannel c : joints[j].channels) {
          out += ' ';
          out += kChannelNames[static_cast<int>(c)];
        }
        out += '\n';
        stack.push_back({j, true});
        for (auto c = children[j].rbegin(); c != children[j].rend(); ++c)
          stack.push_back({*c, false});
      } else {
        if (joints[j].has_end_site) {
          out += ind + "\tEnd Site\n" + ind + "\t{\n" + ind + "\t\tOFFSET ";
          AppendVec(out, joints[j].end_site * o_.scale);
          out += "\n" + ind + "\t}\n";
        }
        out += ind + "}\n";
      }
    }

    // Per joint: the full Euler order whose leading axes are the rotation channels, and
    // where each channel takes its value from.
    plan_.assign(J, Out{});
    for (int j = 0; j < J; ++j) {
      int n = 0;
      bool used[3] = {false, false, false};
      for (BvhChannel c : joints[j].channels) {
        if (IsPositionChannel(c)) {
          plan_[j].src.push_back({true, ChannelAxis(c)});
        } else {
          plan_[j].order.axis[n] = ChannelAxis(c);
          used[ChannelAxis(c)] = true;
          plan_[j].src.push_back({false, n++});
        }
      }
      for (int a = 0; a < 3 && n < 3; ++a)
        if (!used[a]) plan_[j].order.axis[n++] = a;
    }
    return out;
  }

  // "MOTION", the frame count and the frame time.
  std::string MotionHeader(std::size_t num_frames) const {
    return "MOTION\nFrames: " + std::to_string(num_frames) +
           "\nFrame Time: " + Num(frame_time_, std::max(precision_, 9)) + "\n";
  }

  // Frame `f`'s line (after Hierarchy): its joints' local rotations `R` and translations `t`.
  void AppendFrame(const Mat3* R, const Vec3* t, std::size_t f, std::string& out) const {
    bool first = true;
    for (int j : order_) {
      const Out& pj = plan_[j];
      if (pj.src.empty()) continue;
      if (!t[j].allFinite() || !R[j].allFinite())
        throw Error("cannot write BVH: frame " + std::to_string(f) + ", joint " +
                    m_.skeleton.names[j] + " has a non-finite value");
      Vec3 e = Vec3::Zero();
      bool have_e = false;
      for (const auto& [is_pos, k] : pj.src) {
        if (!first) out += ' ';
        first = false;
        if (is_pos) {
          AppendNum(out, t[j][k] * o_.scale, precision_);
        } else {
          if (!have_e) {
            e = MatrixToEuler(R[j], pj.order);
            have_e = true;
          }
          const double deg = Rad2Deg(e[k]);
          // Round-off of an exact zero (1e-15 degrees) is written as 0.
          AppendNum(out, std::abs(deg) < 1e-10 ? 0.0 : deg, precision_);
        }
      }
    }
    out += '\n';
  }

  // The default layout for a plain Motion.
  std::vector<BvhJoint> DefaultLayout() const {
    const Skeleton& s = m_.skeleton;
    const int J = s.size();
    std::vector<bool> has_child(J, false);
    for (int j = 1; j < J; ++j) has_child[s.parents[j]] = true;
    std::vector<BvhJoint> joints(J);
    const std::size_t Js = static_cast<std::size_t>(J);
    for (int j = 0; j < J; ++j) {
      bool pos = j == 0 || o_.positions == BvhPositionChannels::kAll;
      if (!pos && o_.positions == BvhPositionChannels::kAnimated) {
        const Vec3& off = s.offsets[j];
        const double tol = 1e-12 * (1.0 + off.norm());
        for (std::size_t f = 0; f < m_.num_frames && !pos; ++f)
          pos = !((m_.translations[f * Js + j] - off).norm() <= tol);
      }
      if (pos)
        joints[j].channels = {BvhChannel::kXposition, BvhChannel::kYposition,
                              BvhChannel::kZposition};
      for (int k = 0; k < 3; ++k)
        joints[j].channels.push_back(
            static_cast<BvhChannel>(static_cast<int>(BvhChannel::kXrotation) + o_.order.axis[k]));
      joints[j].has_end_site = !has_child[j];
    }
    return joints;
  }

 private:
  static void AppendNum(std::string& out, double v, int precision) {
    if (v == 0) v = 0;  // no "-0"
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, precision);
    out.append(buf, r.ptr);
  }
  static std::string Num(double v, int precision) {
    std::string s;
    AppendNum(s, v, precision);
    return s;
  }
  void AppendVec(std::string& out, const Vec3& v) const {
    if (!v.allFinite()) throw Error("cannot write BVH: an offset is not finite");
    for (int i = 0; i < 3; ++i) {
      if (i) out += ' ';
      AppendNum(out, v[i], precision_);
    }
  }

  // Where each channel of a joint's line takes its value from (Hierarchy plans them).
  struct Out {
    EulerOrder order;                       // the full order whose leading axes are the channels
    std::vector<std::pair<bool, int>> src;  // (is position, axis or Euler index)
  };

  const Motion& m_;
  const BvhWriteOptions& o_;
  int precision_ = 6;
  double frame_time_ = 0;
  std::vector<int> order_;  // joints in file (depth-first) order
  std::vector<Out> plan_;
};

}  // namespace

const char* BvhChannelName(BvhChannel c) { return kChannelNames[static_cast<int>(c)]; }

int BvhFile::num_channels() const {
  std::size_t n = 0;
  for (const BvhJoint& j : joints) n += j.channels.size();
  return static_cast<int>(n);
}

BvhFile ParseBvh(std::string_view text, const std::string& source, const BvhReadOptions& options) {
  return Parser(text, source, options).Parse();
}

BvhFile ReadBvh(const std::string& path, const BvhReadOptions& options) {
  const std::string text = ReadFile(path);
  return ParseBvh(text, path, options);
}

Motion ReadBvhMotion(const std::string& path, const BvhReadOptions& options) {
  return ReadBvh(path, options).motion;
}

double BvhRestExtent(const BvhFile& bvh) {
  Skeleton s = bvh.motion.skeleton;
  const bool ref_root = s.HasReferenceRoot();
  if (ref_root)
    for (int j = 1; j < s.size(); ++j)
      if (s.parents[j] == 0) s.offsets[j].setZero();
  const std::vector<Vec3> rest = s.RestPositions();
  std::vector<Vec3> pts;
  for (int j = ref_root ? 1 : 0; j < s.size(); ++j) {
    pts.push_back(rest[j]);
    if (j < static_cast<int>(bvh.joints.size()) && bvh.joints[j].has_end_site)
      pts.push_back(rest[j] + bvh.joints[j].end_site);
  }
  Vec3 lo = pts.empty() ? Vec3::Zero() : pts[0], hi = lo;
  for (const Vec3& p : pts) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return (hi - lo).maxCoeff();
}

BvhUnit GuessBvhUnit(const BvhFile& bvh) {
  static constexpr BvhUnit kUnits[] = {
      {"m", 1.0}, {"cm", 0.01}, {"mm", 0.001}, {"inch", 0.0254}, {"cmu-asf", 0.0254 / 0.45}};
  const double extent = BvhRestExtent(bvh);
  BvhUnit best = kUnits[0];
  double best_err = 1e300;
  for (const BvhUnit& u : kUnits) {
    const double err = std::abs(std::log(std::max(extent, 1e-9) * u.metres / 1.7));
    if (err < best_err) {
      best_err = err;
      best = u;
    }
  }
  return best;
}

std::string FormatBvh(const BvhFile& bvh, const BvhWriteOptions& options) {
  Writer w(bvh.motion, options);
  if (bvh.joints.size() != bvh.motion.skeleton.names.size())
    throw Error("cannot write BVH: " + std::to_string(bvh.joints.size()) +
                " joint layouts for a skeleton of " +
                std::to_string(bvh.motion.skeleton.names.size()) + " joints");
  return w.Format(bvh.joints);
}

std::string FormatBvh(const Motion& motion, const BvhWriteOptions& options) {
  Writer w(motion, options);
  return w.Format(w.DefaultLayout());
}

void WriteBvh(const std::string& path, const BvhFile& bvh, const BvhWriteOptions& options) {
  std::string text;
  try {
    text = FormatBvh(bvh, options);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  WriteFileAtomic(path, text);
}

void WriteBvh(const std::string& path, const Motion& motion, const BvhWriteOptions& options) {
  std::string text;
  try {
    text = FormatBvh(motion, options);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  WriteFileAtomic(path, text);
}

struct BvhStreamWriter::Impl {
  Impl(const std::string& p, const Skeleton& skeleton, double fps, const BvhWriteOptions& o)
      : path(p), options(o), layout(Layout(skeleton, fps)), writer(layout, options) {}
  ~Impl() {
    if (fd >= 0) ::close(fd);
  }
  static Motion Layout(const Skeleton& skeleton, double fps) {
    Motion m;
    m.skeleton = skeleton;
    m.fps = fps;
    return m;
  }
  [[noreturn]] void Fail(const char* what, int err) const {
    throw Error(path + ": cannot write (" + what + ": " + std::strerror(err) + ")");
  }
  // Moves the frame lines held so far into the temporary file.
  void Flush() {
    std::size_t done = 0;
    while (done < lines.size()) {
      const ssize_t w = ::write(fd, lines.data() + done, lines.size() - done);
      if (w < 0) {
        if (errno == EINTR) continue;
        Fail("write", errno);
      }
      done += static_cast<std::size_t>(w);
    }
    lines.clear();
  }

  static constexpr std::size_t kBuffer = 1 << 20;  // bytes of frame lines held before a write
  std::string path;
  BvhWriteOptions options;
  Motion layout;  // the skeleton and frame rate, no frames
  Writer writer;
  std::string hierarchy;
  std::string lines;
  std::size_t frames = 0;
  int fd = -1;  // the temporary file of the frame lines, already unlinked
  bool committed = false;
};

BvhStreamWriter::BvhStreamWriter(const std::string& path, const Skeleton& skeleton, double fps,
                                 const BvhWriteOptions& options) {
  if (options.positions == BvhPositionChannels::kAnimated)
    throw Error(path +
                ": cannot write BVH: a streamed BVH needs kRootOnly or kAll position channels "
                "(kAnimated must see every frame before the header)");
  try {
    impl_ = std::make_unique<Impl>(path, skeleton, fps, options);
    impl_->hierarchy = impl_->writer.Hierarchy(impl_->writer.DefaultLayout());
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  // A target that cannot be written (a missing folder, no permission) fails now, with
  // AtomicFile's messages, not after the whole take.
  { AtomicFile probe(path); }
  const std::string tmpl = path + ".frames-XXXXXX";
  std::vector<char> name(tmpl.begin(), tmpl.end());
  name.push_back('\0');
  impl_->fd = ::mkstemp(name.data());
  if (impl_->fd < 0) impl_->Fail("creating a temporary file failed", errno);
  ::unlink(name.data());
  impl_->lines.reserve(Impl::kBuffer + 4096);
}

BvhStreamWriter::~BvhStreamWriter() = default;

void BvhStreamWriter::Append(const Motion& frames) {
  Impl& d = *impl_;
  if (d.committed) throw Error(d.path + ": cannot write (the file was already committed)");
  const std::size_t J = d.layout.skeleton.names.size();
  const std::size_t n = frames.num_frames * J;
  if (frames.skeleton.names.size() != J || frames.rotations.size() != n ||
      frames.translations.size() != n)
    throw Error(d.path + ": cannot write BVH: " + std::to_string(frames.num_frames) +
                " frames of " + std::to_string(frames.skeleton.names.size()) + " joints (" +
                std::to_string(frames.rotations.size()) + " rotations, " +
                std::to_string(frames.translations.size()) +
                " translations) appended to a skeleton of " + std::to_string(J) + " joints");
  for (std::size_t f = 0; f < frames.num_frames; ++f) {
    try {
      d.writer.AppendFrame(&frames.rotations[f * J], &frames.translations[f * J], d.frames,
                           d.lines);
    } catch (const Error& e) {
      throw Error(d.path + ": " + e.what());
    }
    ++d.frames;
    if (d.lines.size() >= Impl::kBuffer) d.Flush();
  }
}

std::size_t BvhStreamWriter::num_frames() const { return impl_->frames; }

void BvhStreamWriter::Commit() {
  Impl& d = *impl_;
  if (d.committed) throw Error(d.path + ": cannot write (the file was already committed)");
  d.Flush();
  AtomicFile out(d.path);
  out.Write(d.hierarchy);
  out.Write(d.writer.MotionHeader(d.frames));
  if (::lseek(d.fd, 0, SEEK_SET) != 0) d.Fail("seek", errno);
  d.lines.resize(Impl::kBuffer);
  while (true) {
    const ssize_t r = ::read(d.fd, d.lines.data(), d.lines.size());
    if (r < 0) {
      if (errno == EINTR) continue;
      d.Fail("reading the temporary file back", errno);
    }
    if (r == 0) break;
    out.Write(d.lines.data(), static_cast<std::size_t>(r));
  }
  d.lines.clear();
  out.Commit();
  d.committed = true;
}

}  // namespace ap
