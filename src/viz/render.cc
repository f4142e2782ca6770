// Software pose renderer and PNG I/O; see render.h.
#include "viz/render.h"

#include <png.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/motion.h"
#include "core/skeleton.h"
#include "io/bvh.h"

namespace ap {

// ---------------------------------------------------------------- image

Image::Image(int w, int h, Rgb fill) : width(w), height(h) {
  if (w < 0 || h < 0 || (w > 0 && h > (1 << 28) / w))
    throw Error("image: bad size " + std::to_string(w) + "x" + std::to_string(h));
  pixels.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3);
  for (std::size_t i = 0; i < pixels.size(); i += 3) {
    pixels[i] = fill.r;
    pixels[i + 1] = fill.g;
    pixels[i + 2] = fill.b;
  }
}

Rgb Image::At(int x, int y) const {
  const std::size_t i = (static_cast<std::size_t>(y) * width + x) * 3;
  return {pixels[i], pixels[i + 1], pixels[i + 2]};
}

void Image::Set(int x, int y, Rgb c) {
  if (!Contains(x, y)) return;
  const std::size_t i = (static_cast<std::size_t>(y) * width + x) * 3;
  pixels[i] = c.r;
  pixels[i + 1] = c.g;
  pixels[i + 2] = c.b;
}

namespace {

std::uint8_t ToByte(double v) {
  return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0, 255.0)));
}

Rgb Mix(Rgb a, Rgb b, double t) {
  return {ToByte(a.r + (b.r - a.r) * t), ToByte(a.g + (b.g - a.g) * t),
          ToByte(a.b + (b.b - a.b) * t)};
}

// Axis-aligned pixel rectangle [x0, x1) x [y0, y1) that drawing is clipped to.
struct Clip {
  int x0, y0, x1, y1;
};

void Blend(Image* img, int x, int y, Rgb c, double coverage) {
  if (coverage <= 0) return;
  const std::size_t i = (static_cast<std::size_t>(y) * img->width + x) * 3;
  std::uint8_t* p = &img->pixels[i];
  if (coverage >= 1) {
    p[0] = c.r;
    p[1] = c.g;
    p[2] = c.b;
    return;
  }
  p[0] = ToByte(p[0] + (c.r - p[0]) * coverage);
  p[1] = ToByte(p[1] + (c.g - p[1]) * coverage);
  p[2] = ToByte(p[2] + (c.b - p[2]) * coverage);
}

// Anti-aliased capsule (thick line with round caps) from (ax, ay) to (bx, by), radius r pixels;
// a disc when both ends coincide. Coverage is the pixel centre's distance to the segment.
void DrawCapsule(Image* img, const Clip& clip, double ax, double ay, double bx, double by, double r,
                 Rgb c) {
  if (!std::isfinite(ax) || !std::isfinite(ay) || !std::isfinite(bx) || !std::isfinite(by)) return;
  const double pad = r + 1.0;
  const double fx0 = std::max<double>(clip.x0, std::floor(std::min(ax, bx) - pad));
  const double fy0 = std::max<double>(clip.y0, std::floor(std::min(ay, by) - pad));
  const double fx1 = std::min<double>(clip.x1, std::ceil(std::max(ax, bx) + pad));
  const double fy1 = std::min<double>(clip.y1, std::ceil(std::max(ay, by) + pad));
  if (fx0 >= fx1 || fy0 >= fy1) return;
  const int x0 = static_cast<int>(fx0), y0 = static_cast<int>(fy0);
  const int x1 = static_cast<int>(fx1), y1 = static_cast<int>(fy1);
  const double dx = bx - ax, dy = by - ay;
  const double len2 = dx * dx + dy * dy;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      const double px = x + 0.5 - ax, py = y + 0.5 - ay;
      double t = len2 > 0 ? (px * dx + py * dy) / len2 : 0.0;
      t = std::clamp(t, 0.0, 1.0);
      const double ex = px - t * dx, ey = py - t * dy;
      const double d = std::sqrt(ex * ex + ey * ey);
      Blend(img, x, y, c, std::clamp(r + 0.5 - d, 0.0, 1.0));
    }
  }
}

void FillRect(Image* img, const Clip& clip, int x0, int y0, int x1, int y1, Rgb c) {
  x0 = std::max(x0, clip.x0);
  y0 = std::max(y0, clip.y0);
  x1 = std::min(x1, clip.x1);
  y1 = std::min(y1, clip.y1);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) Blend(img, x, y, c, 1.0);
}

// ---------------------------------------------------------------- font

// 5x7 glyphs, one byte per row, bit 4 = leftmost column.
struct Glyph {
  char c;
  std::uint8_t rows[7];
};
constexpr Glyph kFont[] = {
    {'0', {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E}},
    {'1', {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'2', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F}},
    {'3', {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E}},
    {'4', {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02}},
    {'5', {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E}},
    {'6', {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E}},
    {'7', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
    {'8', {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E}},
    {'9', {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C}},
    {'A', {0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11}},
    {'B', {0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E}},
    {'C', {0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E}},
    {'D', {0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C}},
    {'E', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F}},
    {'F', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10}},
    {'G', {0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F}},
    {'H', {0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}},
    {'I', {0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C}},
    {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}},
    {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F}},
    {'M', {0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11}},
    {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
    {'O', {0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}},
    {'P', {0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10}},
    {'Q', {0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D}},
    {'R', {0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11}},
    {'S', {0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E}},
    {'T', {0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}},
    {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04}},
    {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A}},
    {'X', {0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11}},
    {'Y', {0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04}},
    {'Z', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F}},
    {' ', {0, 0, 0, 0, 0, 0, 0}},
    {'.', {0, 0, 0, 0, 0, 0x0C, 0x0C}},
    {',', {0, 0, 0, 0, 0x0C, 0x04, 0x08}},
    {':', {0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0}},
    {';', {0, 0x0C, 0x0C, 0, 0x0C, 0x04, 0x08}},
    {'-', {0, 0, 0, 0x1F, 0, 0, 0}},
    {'_', {0, 0, 0, 0, 0, 0, 0x1F}},
    {'/', {0, 0x01, 0x02, 0x04, 0x08, 0x10, 0}},
    {'\\', {0, 0x10, 0x08, 0x04, 0x02, 0x01, 0}},
    {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}},
    {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}},
    {'[', {0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E}},
    {']', {0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E}},
    {'+', {0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0}},
    {'=', {0, 0, 0x1F, 0, 0x1F, 0, 0}},
    {'<', {0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02}},
    {'>', {0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08}},
    {'#', {0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A}},
    {'%', {0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03}},
    {'\'', {0x0C, 0x04, 0x08, 0, 0, 0, 0}},
    {'"', {0x0A, 0x0A, 0x0A, 0, 0, 0, 0}},
    {'!', {0x04, 0x04, 0x04, 0x04, 0x04, 0, 0x04}},
    {'?', {0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04}},
    {'*', {0, 0x04, 0x15, 0x0E, 0x15, 0x04, 0}},
    {'|', {0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'^', {0x04, 0x0A, 0x11, 0, 0, 0, 0}},
    {'~', {0, 0, 0x08, 0x15, 0x02, 0, 0}},
};

const Glyph& FindGlyph(char c) {
  if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  for (const Glyph& g : kFont)
    if (g.c == c) return g;
  for (const Glyph& g : kFont)
    if (g.c == '?') return g;
  return kFont[0];
}

constexpr int kGlyphAdvance = 6;  // 5 columns and one of space
constexpr int kGlyphHeight = 7;

}  // namespace

int TextWidth(const std::string& text, int scale) {
  if (text.empty()) return 0;
  return (static_cast<int>(text.size()) * kGlyphAdvance - 1) * std::max(scale, 1);
}

int DrawText(Image* img, int x, int y, const std::string& text, Rgb color, int scale) {
  scale = std::max(scale, 1);
  const Clip clip{0, 0, img->width, img->height};
  int cx = x;
  for (char ch : text) {
    const Glyph& g = FindGlyph(ch);
    for (int row = 0; row < kGlyphHeight; ++row)
      for (int col = 0; col < 5; ++col)
        if (g.rows[row] & (0x10 >> col))
          FillRect(img, clip, cx + col * scale, y + row * scale, cx + (col + 1) * scale,
                   y + (row + 1) * scale, color);
    cx += kGlyphAdvance * scale;
  }
  return TextWidth(text, scale);
}

void DrawLine(Image* img, double ax, double ay, double bx, double by, double width, Rgb color) {
  // A capsule of radius r covers about 2r + 1 pixels across.
  DrawCapsule(img, Clip{0, 0, img->width, img->height}, ax, ay, bx, by,
              std::max(0.0, (width - 1) / 2), color);
}

void FillRect(Image* img, int x0, int y0, int x1, int y1, Rgb color) {
  FillRect(img, Clip{0, 0, img->width, img->height}, x0, y0, x1, y1, color);
}

// ---------------------------------------------------------------- colours, sides

Rgb ErrorColor(double value, double max_value) {
  double t = max_value > 0 && std::isfinite(value) ? value / max_value : 1.0;
  t = std::clamp(t, 0.0, 1.0);
  const Rgb green{30, 170, 60}, yellow{235, 200, 20}, red{210, 30, 30};
  return t < 0.5 ? Mix(green, yellow, t * 2) : Mix(yellow, red, (t - 0.5) * 2);
}

Rgb PaletteColor(int i) {
  // Ten colours, so that the results page's methods (with IK) each have their own.
  static const Rgb kPalette[] = {{40, 100, 200},  {230, 120, 20}, {40, 160, 70}, {150, 70, 190},
                                 {200, 40, 60},   {30, 160, 170}, {140, 90, 50}, {225, 110, 180},
                                 {115, 115, 115}, {175, 175, 30}};
  const int n = static_cast<int>(sizeof(kPalette) / sizeof(kPalette[0]));
  return kPalette[((i % n) + n) % n];
}

std::vector<int> SidesFromNames(const std::vector<std::string>& names) {
  auto side_of = [](const std::string& name) {
    std::string low = name;
    for (char& c : low) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    auto starts = [&](const char* p) { return low.rfind(p, 0) == 0; };
    auto ends = [&](const char* p) {
      const std::size_t n = std::strlen(p);
      return low.size() >= n && low.compare(low.size() - n, n, p) == 0;
    };
    // "lThigh", "LHipJoint", "rCollar": one side letter followed by an upper-case letter.
    auto letter_prefix = [&](char side) {
      return name.size() >= 2 && std::tolower(static_cast<unsigned char>(name[0])) == side &&
             std::isupper(static_cast<unsigned char>(name[1]));
    };
    if (starts("left") || starts("l_") || starts("l.") || ends("_l") || ends(".l") ||
        ends("left") || letter_prefix('l'))
      return 1;
    if (starts("right") || starts("r_") || starts("r.") || ends("_r") || ends(".r") ||
        ends("right") || letter_prefix('r'))
      return -1;
    if (low.find("left") != std::string::npos) return 1;
    if (low.find("right") != std::string::npos) return -1;
    return 0;
  };
  std::vector<int> sides(names.size());
  for (std::size_t i = 0; i < names.size(); ++i) sides[i] = side_of(names[i]);
  return sides;
}

RenderSkeleton RenderSkeletonFromRest(const Skeleton& skel, Rgb color) {
  RenderSkeleton r;
  r.positions = skel.RestPositions();
  r.parents = skel.parents;
  r.side = SidesFromNames(skel.names);
  r.color = color;
  return r;
}

RenderSkeleton RenderSkeletonFromMotion(const Motion& motion, std::size_t frame, Rgb color,
                                        double scale) {
  const std::size_t J = static_cast<std::size_t>(motion.num_joints());
  if (frame >= motion.num_frames)
    throw Error("render: frame " + std::to_string(frame) + " out of range (the motion has " +
                std::to_string(motion.num_frames) + " frames)");
  if (motion.rotations.size() < (frame + 1) * J || motion.translations.size() < (frame + 1) * J)
    throw Error("render: motion arrays are shorter than num_frames x joints");
  if (!motion.skeleton.Validate().empty())
    throw Error("render: bad skeleton: " + motion.skeleton.Validate());
  RenderSkeleton r;
  r.positions.resize(J);
  ForwardKinematicsWithTranslations(motion.skeleton, motion.rotations.data() + frame * J,
                                    motion.translations.data() + frame * J, 1, nullptr,
                                    r.positions.data());
  for (Vec3& p : r.positions) p *= scale;
  r.parents = motion.skeleton.parents;
  r.side = SidesFromNames(motion.skeleton.names);
  r.color = color;
  return r;
}

RenderSkeleton RenderSkeletonFromBvh(const BvhFile& bvh, std::size_t frame, double scale,
                                     Rgb color) {
  const Motion& m = bvh.motion;
  const int J = m.num_joints();
  RenderSkeleton r = RenderSkeletonFromMotion(m, frame, color, scale);
  if (bvh.joints.size() == static_cast<std::size_t>(J)) {
    std::vector<Mat3> grot(J);
    std::vector<Vec3> gpos(J);
    ForwardKinematicsWithTranslations(m.skeleton, m.rotations.data() + frame * J,
                                      m.translations.data() + frame * J, 1, grot.data(),
                                      gpos.data());
    for (int j = 0; j < J; ++j) {
      if (!bvh.joints[j].has_end_site) continue;
      r.positions.push_back((gpos[j] + grot[j] * bvh.joints[j].end_site) * scale);
      r.parents.push_back(j);
      r.side.push_back(r.side[j]);
    }
  }
  if (!m.skeleton.HasReferenceRoot()) return r;
  // Joint 0 dropped, the parents re-indexed.
  RenderSkeleton d = r;
  d.positions.erase(d.positions.begin());
  d.side.erase(d.side.begin());
  d.parents.clear();
  for (std::size_t j = 1; j < r.parents.size(); ++j)
    d.parents.push_back(r.parents[j] <= 0 ? -1 : r.parents[j] - 1);
  if (!d.joint_colors.empty()) d.joint_colors.erase(d.joint_colors.begin());
  return d;
}

Image RenderComparisonFilmstrip(const Motion& pred, const Motion& gt, int rows,
                                const RenderOptions& options, double full_red_m) {
  if (pred.skeleton.parents != gt.skeleton.parents)
    throw Error("render: the prediction and the ground truth have different skeletons");
  const std::size_t frames = std::min(pred.num_frames, gt.num_frames);
  if (frames == 0 || rows < 1) throw Error("render: no frame to compare");
  std::vector<std::vector<RenderSkeleton>> strip;
  std::vector<std::string> labels;
  for (int i = 0; i < rows; ++i) {
    const std::size_t f = frames * static_cast<std::size_t>(2 * i + 1) /
                          static_cast<std::size_t>(2 * rows);  // the middles of equal parts
    RenderSkeleton p = RenderSkeletonFromMotion(pred, f, {40, 100, 200});
    const RenderSkeleton g = RenderSkeletonFromMotion(gt, f, {230, 120, 30});
    double err = 0;
    for (std::size_t j = 0; j < p.positions.size(); ++j) {
      const double e = (p.positions[j] - g.positions[j]).norm();
      p.joint_colors.push_back(ErrorColor(e, full_red_m));
      err += e / static_cast<double>(p.positions.size());
    }
    strip.push_back({g, p});
    char label[96];
    std::snprintf(label, sizeof label, "frame %zu  MPJPE %.1f cm", f, 100 * err);
    labels.push_back(label);
  }
  return RenderFilmstrip(strip, options, labels);
}

std::string ViewName(View v) {
  switch (v) {
    case View::kFront:
      return "FRONT";
    case View::kSide:
      return "SIDE (FROM LEFT)";
    case View::kTop:
      return "TOP";
  }
  return "?";
}

// ---------------------------------------------------------------- rendering

namespace {

// Orthographic camera: image x grows along `right`, image y grows against `up`; `dir` points
// from the camera into the scene (larger depth = farther).
struct Basis {
  Vec3 right, up, dir;
};

Basis ViewBasis(View v, double elevation_deg) {
  const double e = elevation_deg * 3.14159265358979323846 / 180.0;
  const double s = std::sin(e), c = std::cos(e);
  Basis b;
  switch (v) {
    case View::kFront:  // camera at +Z looking along -Z, tilted down by e
      b.right = Vec3(1, 0, 0);
      b.dir = Vec3(0, -s, -c);
      break;
    case View::kSide:  // camera at +X (the body's left) looking along -X
      b.right = Vec3(0, 0, -1);
      b.dir = Vec3(-c, -s, 0);
      break;
    case View::kTop:  // looking down -Y, +Z toward the image bottom
      b.right = Vec3(1, 0, 0);
      b.dir = Vec3(0, -1, 0);
      break;
  }
  b.up = b.right.cross(b.dir);
  return b;
}

struct Framing {
  double scale = 1;       // pixels per metre
  double cu = 0, cv = 0;  // world (right, up) coordinate at the view's centre
  double px = 0, py = 0;  // that centre in view pixels (relative to the view's corner)
};

struct Bounds {
  double u0 = std::numeric_limits<double>::infinity(), u1 = -u0, v0 = u0, v1 = -u0;
  void Add(double u, double v) {
    u0 = std::min(u0, u);
    u1 = std::max(u1, u);
    v0 = std::min(v0, v);
    v1 = std::max(v1, v);
  }
  bool empty() const { return !(u0 <= u1); }
};

void CheckSkeleton(const RenderSkeleton& s, std::size_t index) {
  const std::string where = "render: skeleton " + std::to_string(index) + ": ";
  const std::size_t n = s.positions.size();
  if (s.parents.size() != n)
    throw Error(where + std::to_string(n) + " positions but " + std::to_string(s.parents.size()) +
                " parents");
  if (!s.side.empty() && s.side.size() != n)
    throw Error(where + "side has " + std::to_string(s.side.size()) + " entries, want " +
                std::to_string(n));
  if (!s.joint_colors.empty() && s.joint_colors.size() != n)
    throw Error(where + "joint_colors has " + std::to_string(s.joint_colors.size()) +
                " entries, want " + std::to_string(n));
  for (std::size_t j = 0; j < n; ++j) {
    const int p = s.parents[j];
    if (p < -1 || p >= static_cast<int>(n) || p == static_cast<int>(j))
      throw Error(where + "joint " + std::to_string(j) + " has bad parent " + std::to_string(p));
    if (!s.positions[j].allFinite())
      throw Error(where + "joint " + std::to_string(j) + " position is not finite");
  }
}

void CheckOptions(const RenderOptions& o) {
  if (o.views.empty()) throw Error("render: no views");
  if (o.view_width < 16 || o.view_width > 4096 || o.view_height < 16 || o.view_height > 4096)
    throw Error("render: view size " + std::to_string(o.view_width) + "x" +
                std::to_string(o.view_height) + " outside 16..4096");
  if (!std::isfinite(o.elevation_deg) || std::abs(o.elevation_deg) > 89)
    throw Error("render: elevation_deg must be within [-89, 89]");
  if (!(o.grid_cell > 0) || !std::isfinite(o.grid_cell)) throw Error("render: grid_cell <= 0");
  if (o.ground_y && !std::isfinite(*o.ground_y)) throw Error("render: ground_y is not finite");
}

// Points that framing must show: joints, markers and their axis tips.
void CollectPoints(const std::vector<RenderSkeleton>& skels,
                   const std::vector<RenderMarker>& markers, std::vector<Vec3>* out) {
  for (const RenderSkeleton& s : skels)
    out->insert(out->end(), s.positions.begin(), s.positions.end());
  for (const RenderMarker& m : markers) {
    if (!m.position.allFinite()) throw Error("render: marker position is not finite");
    out->push_back(m.position);
    if (m.rotation)
      for (int a = 0; a < 3; ++a) out->push_back(m.position + m.rotation->col(a) * m.axis_length);
  }
}

struct Layout {
  int label_h;    // band at the top of each view for its name
  int caption_h;  // band at the top of the image
};

// One drawable thing in a view, painted far to near.
struct Item {
  double depth;
  enum Kind { kBone, kDisc, kSquare } kind;
  Vec3 a, b;
  Rgb color;
  double radius;
};

class ViewPainter {
 public:
  ViewPainter(Image* img, const Clip& clip, const Basis& basis, const Framing& f)
      : img_(img), clip_(clip), basis_(basis), f_(f) {}

  void Project(const Vec3& p, double* x, double* y) const {
    *x = clip_.x0 + f_.px + (p.dot(basis_.right) - f_.cu) * f_.scale;
    *y = clip_.y0 + f_.py - (p.dot(basis_.up) - f_.cv) * f_.scale;
  }
  double Depth(const Vec3& p) const { return p.dot(basis_.dir); }

  void Line(const Vec3& a, const Vec3& b, double r, Rgb c) const {
    double ax, ay, bx, by;
    Project(a, &ax, &ay);
    Project(b, &bx, &by);
    DrawCapsule(img_, clip_, ax, ay, bx, by, r, c);
  }
  void Square(const Vec3& p, double half, Rgb c) const {
    double x, y;
    Project(p, &x, &y);
    const int x0 = static_cast<int>(std::lround(x - half)),
              y0 = static_cast<int>(std::lround(y - half));
    const int x1 = static_cast<int>(std::lround(x + half)),
              y1 = static_cast<int>(std::lround(y + half));
    FillRect(img_, clip_, x0 - 1, y0 - 1, x1 + 1, y1 + 1, Rgb{20, 20, 20});
    FillRect(img_, clip_, x0, y0, x1, y1, c);
  }
  void Paint(const Item& it) const {
    switch (it.kind) {
      case Item::kBone:
        Line(it.a, it.b, it.radius, it.color);
        break;
      case Item::kDisc:
        Line(it.a, it.a, it.radius, it.color);
        break;
      case Item::kSquare:
        Square(it.a, it.radius, it.color);
        break;
    }
  }

 private:
  Image* img_;
  Clip clip_;
  Basis basis_;
  Framing f_;
};

double GroundHeight(const RenderOptions& o, const std::vector<Vec3>& points) {
  if (o.ground_y) return *o.ground_y;
  double lowest = 0.0;
  for (const Vec3& p : points) lowest = std::min(lowest, p.y());
  return lowest;
}

// Grid lines on y = ground over [x0, x1] x [z0, z1] (rounded out to whole cells).
void DrawGrid(const ViewPainter& vp, const RenderOptions& o, double ground, double x0, double x1,
              double z0, double z1) {
  const double c = o.grid_cell;
  const double gx0 = std::floor(x0 / c) * c, gx1 = std::ceil(x1 / c) * c;
  const double gz0 = std::floor(z0 / c) * c, gz1 = std::ceil(z1 / c) * c;
  const double nxd = (gx1 - gx0) / c, nzd = (gz1 - gz0) / c;
  if (!(nxd <= 400) || !(nzd <= 400)) return;  // cells far too small to draw
  const int nx = static_cast<int>(std::lround(nxd));
  const int nz = static_cast<int>(std::lround(nzd));
  const Rgb axis = Mix(o.grid_color, Rgb{0, 0, 0}, 0.25);
  for (int i = 0; i <= nx; ++i) {
    const double x = gx0 + i * c;
    const bool origin = std::abs(x) < 1e-9 * c + 1e-12;
    vp.Line(Vec3(x, ground, gz0), Vec3(x, ground, gz1), 0.55, origin ? axis : o.grid_color);
  }
  for (int i = 0; i <= nz; ++i) {
    const double z = gz0 + i * c;
    const bool origin = std::abs(z) < 1e-9 * c + 1e-12;
    vp.Line(Vec3(gx0, ground, z), Vec3(gx1, ground, z), 0.55, origin ? axis : o.grid_color);
  }
}

// World axes in the view's lower-right corner: X red, Y green, Z blue, with letters.
void DrawAxesGlyph(Image* img, const Clip& clip, const Basis& b, int text_scale) {
  const double len = 22;
  const double ox = clip.x1 - 34, oy = clip.y1 - 34;
  const Rgb colors[3] = {{200, 40, 40}, {30, 150, 50}, {40, 70, 210}};
  const char* names[3] = {"X", "Y", "Z"};
  const int ts = std::max(1, text_scale - 1);
  for (int a = 0; a < 3; ++a) {
    const Vec3 axis = Vec3::Unit(a);
    const double dx = axis.dot(b.right) * len, dy = -axis.dot(b.up) * len;
    if (std::hypot(dx, dy) < 0.5 * len) {  // points (nearly) along the view: draw a dot
      DrawCapsule(img, clip, ox, oy, ox, oy, 2.0, colors[a]);
      continue;
    }
    DrawCapsule(img, clip, ox, oy, ox + dx, oy + dy, 1.0, colors[a]);
    const double lx = ox + dx * 1.35 - 2.5 * ts, ly = oy + dy * 1.35 - 3.5 * ts;
    DrawText(img, static_cast<int>(std::lround(lx)), static_cast<int>(std::lround(ly)), names[a],
             colors[a], ts);
  }
}

// Renders rows of views into a fresh image.
Image RenderRows(const std::vector<std::vector<RenderSkeleton>>& rows,
                 const std::vector<std::vector<RenderMarker>>& row_markers,
                 const std::vector<std::string>& row_labels, const RenderOptions& o) {
  CheckOptions(o);
  if (rows.empty()) throw Error("render: nothing to draw (no rows)");
  if (rows.size() > 64) throw Error("render: more than 64 filmstrip rows");
  for (const auto& row : rows)
    for (std::size_t i = 0; i < row.size(); ++i) CheckSkeleton(row[i], i);

  const int ts = std::max(1, o.text_scale);
  Layout layout;
  layout.label_h = kGlyphHeight * ts + 10;
  layout.caption_h = kGlyphHeight * ts + 14;
  const int nviews = static_cast<int>(o.views.size());
  const int nrows = static_cast<int>(rows.size());
  const int W = nviews * o.view_width;
  const int H = layout.caption_h + nrows * o.view_height;
  Image img(W, H, o.background);

  // Points per row; ground over everything (one ground for the whole picture).
  static const std::vector<RenderMarker> kNoMarkers;
  std::vector<std::vector<Vec3>> row_points(rows.size());
  std::vector<Vec3> all_points;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    CollectPoints(rows[r], r < row_markers.size() ? row_markers[r] : kNoMarkers, &row_points[r]);
    all_points.insert(all_points.end(), row_points[r].begin(), row_points[r].end());
  }
  const double ground = GroundHeight(o, all_points);
  // The ground plane under the framed points is part of what must show (feet stand on it).
  auto with_ground = [&](std::vector<Vec3> pts) {
    const std::size_t n = pts.size();
    for (std::size_t i = 0; i < n; ++i) pts.push_back(Vec3(pts[i].x(), ground, pts[i].z()));
    if (pts.empty()) pts.push_back(Vec3(0, ground, 0));
    return pts;
  };

  // Framing: the bounds of each view over a set of points; one scale for all views and rows.
  std::vector<Basis> bases;
  for (View v : o.views) bases.push_back(ViewBasis(v, o.elevation_deg));
  auto view_bounds = [&](const std::vector<Vec3>& pts) {
    std::vector<Bounds> bs(o.views.size());
    for (std::size_t k = 0; k < o.views.size(); ++k)
      for (const Vec3& p : pts) bs[k].Add(p.dot(bases[k].right), p.dot(bases[k].up));
    // FRONT and SIDE share their vertical range so the ground sits on one row in both.
    Bounds upright;
    for (std::size_t k = 0; k < o.views.size(); ++k)
      if (o.views[k] != View::kTop)
        upright.Add(bs[k].u0, bs[k].v0), upright.Add(bs[k].u1, bs[k].v1);
    for (std::size_t k = 0; k < o.views.size(); ++k)
      if (o.views[k] != View::kTop) bs[k].v0 = upright.v0, bs[k].v1 = upright.v1;
    return bs;
  };
  std::vector<std::vector<Bounds>> row_bounds;
  const std::vector<Bounds> all_bounds = view_bounds(with_ground(all_points));
  if (o.recenter_each_row)
    for (const auto& pts : row_points) row_bounds.push_back(view_bounds(with_ground(pts)));
  const double avail_w = std::max(8.0, o.view_width - 2 * o.margin_px);
  const double avail_h = std::max(8.0, o.view_height - layout.label_h - 2 * o.margin_px);
  const double min_extent = 0.25;  // metres: a single point still gets a sensible scale
  double scale = std::numeric_limits<double>::infinity();
  auto fit = [&](const std::vector<Bounds>& bs) {
    for (const Bounds& b : bs) {
      scale = std::min(scale, avail_w / std::max(min_extent, b.u1 - b.u0));
      scale = std::min(scale, avail_h / std::max(min_extent, b.v1 - b.v0));
    }
  };
  if (o.recenter_each_row)
    for (const auto& bs : row_bounds) fit(bs);
  else
    fit(all_bounds);

  const Rgb legend_color = Mix(o.text_color, o.background, 0.35);
  // Caption band and legend.
  DrawText(&img, 8, 7, o.caption, o.text_color, ts);
  {
    const std::string legend = "LEFT LIGHT, RIGHT DARK. GRID " +
                               std::to_string(static_cast<int>(std::lround(o.grid_cell * 100))) +
                               " CM";
    const int lts = std::max(1, ts - 1);
    const int lw = TextWidth(legend, lts);
    const int cw = TextWidth(o.caption, ts);
    if (16 + cw + 16 + lw <= W)
      DrawText(&img, W - lw - 8, 7 + (ts - lts) * kGlyphHeight / 2, legend, legend_color, lts);
  }

  for (int r = 0; r < nrows; ++r) {
    const auto& skels = rows[r];
    const auto& markers = r < static_cast<int>(row_markers.size()) ? row_markers[r] : kNoMarkers;
    // The grid covers the points (one spare cell around) and all the ground the views show.
    double gx0 = 0, gx1 = 0, gz0 = 0, gz1 = 0;
    {
      const std::vector<Vec3>& pts = row_points[r];
      Bounds xz;
      for (const Vec3& p : pts) xz.Add(p.x(), p.z());
      if (xz.empty()) xz.Add(0, 0);
      gx0 = xz.u0 - o.grid_cell;
      gx1 = xz.u1 + o.grid_cell;
      gz0 = xz.v0 - o.grid_cell;
      gz1 = xz.v1 + o.grid_cell;
      const double hw = 0.5 * o.view_width / scale;
      const double hh = 0.5 * (o.view_height - layout.label_h) / scale;
      for (int k = 0; k < nviews; ++k) {
        const Bounds& b = o.recenter_each_row ? row_bounds[r][k] : all_bounds[k];
        const double cu = 0.5 * (b.u0 + b.u1), cv = 0.5 * (b.v0 + b.v1);
        if (o.views[k] != View::kSide) {  // FRONT and TOP: u = x
          gx0 = std::min(gx0, cu - hw);
          gx1 = std::max(gx1, cu + hw);
        }
        if (o.views[k] == View::kSide) {  // u = -z
          gz0 = std::min(gz0, -cu - hw);
          gz1 = std::max(gz1, -cu + hw);
        }
        if (o.views[k] == View::kTop) {  // v = -z
          gz0 = std::min(gz0, -cv - hh);
          gz1 = std::max(gz1, -cv + hh);
        }
      }
    }
    for (int k = 0; k < nviews; ++k) {
      const Clip clip{k * o.view_width, layout.caption_h + r * o.view_height,
                      (k + 1) * o.view_width, layout.caption_h + (r + 1) * o.view_height};
      const Bounds& b = o.recenter_each_row ? row_bounds[r][k] : all_bounds[k];
      Framing f;
      f.scale = scale;
      f.cu = 0.5 * (b.u0 + b.u1);
      f.cv = 0.5 * (b.v0 + b.v1);
      f.px = 0.5 * o.view_width;
      f.py = layout.label_h + 0.5 * (o.view_height - layout.label_h);
      const ViewPainter vp(&img, clip, bases[k], f);

      if (o.draw_grid) DrawGrid(vp, o, ground, gx0, gx1, gz0, gz1);

      std::vector<Item> items;
      for (const RenderSkeleton& s : skels) {
        const Rgb left = Mix(s.color, Rgb{255, 255, 255}, 0.5);
        const Rgb right = Mix(s.color, Rgb{0, 0, 0}, 0.4);
        auto bone_color = [&](std::size_t j) {
          const int side = s.side.empty() ? 0 : s.side[j];
          return side > 0 ? left : side < 0 ? right : s.color;
        };
        // A disc is painted just after the nearest of its bones, so it sits on its own bones
        // but stays behind bones nearer to the camera.
        std::vector<double> disc_depth(s.positions.size());
        for (std::size_t j = 0; j < s.positions.size(); ++j)
          disc_depth[j] = vp.Depth(s.positions[j]);
        for (std::size_t j = 0; j < s.positions.size(); ++j) {
          const int p = s.parents[j];
          if (p < 0) continue;
          const Vec3& a = s.positions[p];
          const Vec3& c = s.positions[j];
          const double d = 0.5 * (vp.Depth(a) + vp.Depth(c));
          items.push_back({d, Item::kBone, a, c, bone_color(j), o.bone_radius_px});
          disc_depth[j] = std::min(disc_depth[j], d);
          disc_depth[p] = std::min(disc_depth[p], d);
        }
        if (s.draw_joints) {
          for (std::size_t j = 0; j < s.positions.size(); ++j) {
            const Rgb jc =
                s.joint_colors.empty() ? Mix(bone_color(j), Rgb{0, 0, 0}, 0.15) : s.joint_colors[j];
            items.push_back({disc_depth[j] - 1e-9, Item::kDisc, s.positions[j], s.positions[j], jc,
                             o.joint_radius_px});
          }
        }
      }
      for (const RenderMarker& m : markers) {
        if (m.rotation) {
          const Rgb axis_colors[3] = {{220, 40, 40}, {30, 170, 50}, {40, 70, 230}};
          for (int a = 0; a < 3; ++a) {
            const Vec3 tip = m.position + m.rotation->col(a) * m.axis_length;
            items.push_back({0.5 * (vp.Depth(m.position) + vp.Depth(tip)), Item::kBone, m.position,
                             tip, axis_colors[a], 1.2});
          }
        }
        items.push_back({vp.Depth(m.position) - 2e-6, Item::kSquare, m.position, m.position,
                         m.color, 0.5 * std::max(2, m.size_px)});
      }
      std::stable_sort(items.begin(), items.end(),
                       [](const Item& x, const Item& y) { return x.depth > y.depth; });
      for (const Item& it : items) vp.Paint(it);

      // Labels and frame lines.
      DrawText(&img, clip.x0 + 8, clip.y0 + 6, ViewName(o.views[k]), o.text_color, ts);
      if (k == 0 && r < static_cast<int>(row_labels.size()) && !row_labels[r].empty())
        DrawText(&img, clip.x0 + 8, clip.y1 - 8 - kGlyphHeight * ts, row_labels[r], o.text_color,
                 ts);
      DrawAxesGlyph(&img, clip, bases[k], ts);
      const Rgb sep = Mix(o.background, Rgb{0, 0, 0}, 0.3);
      if (k > 0) FillRect(&img, Clip{0, 0, W, H}, clip.x0, clip.y0, clip.x0 + 1, clip.y1, sep);
      FillRect(&img, Clip{0, 0, W, H}, clip.x0, clip.y0, clip.x1, clip.y0 + 1, sep);
    }
  }
  return img;
}

}  // namespace

Image RenderPose(const std::vector<RenderSkeleton>& skeletons, const RenderOptions& options,
                 const std::vector<RenderMarker>& markers) {
  return RenderRows({skeletons}, {markers}, {}, options);
}

Image RenderFilmstrip(const std::vector<std::vector<RenderSkeleton>>& rows,
                      const RenderOptions& options, const std::vector<std::string>& row_labels,
                      const std::vector<std::vector<RenderMarker>>& row_markers) {
  return RenderRows(rows, row_markers, row_labels, options);
}

// ---------------------------------------------------------------- PNG

void WritePng(const std::string& path, const Image& img) {
  if (img.width <= 0 || img.height <= 0 ||
      img.pixels.size() != static_cast<std::size_t>(img.width) * img.height * 3)
    throw Error(path + ": cannot write PNG: bad image (" + std::to_string(img.width) + "x" +
                std::to_string(img.height) + ", " + std::to_string(img.pixels.size()) + " bytes)");
  png_image pi;
  std::memset(&pi, 0, sizeof(pi));
  pi.version = PNG_IMAGE_VERSION;
  pi.width = static_cast<png_uint_32>(img.width);
  pi.height = static_cast<png_uint_32>(img.height);
  pi.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  if (!png_image_write_to_memory(&pi, nullptr, &size, 0, img.pixels.data(), 0, nullptr))
    throw Error(path + ": cannot encode PNG: " + pi.message);
  std::vector<unsigned char> buf(size);
  if (!png_image_write_to_memory(&pi, buf.data(), &size, 0, img.pixels.data(), 0, nullptr))
    throw Error(path + ": cannot encode PNG: " + pi.message);

  WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(buf.data()), size));
}

Image ReadPng(const std::string& path) {
  png_image pi;
  std::memset(&pi, 0, sizeof(pi));
  pi.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&pi, path.c_str()))
    throw Error(path + ": cannot read PNG: " + pi.message);
  if (pi.width == 0 || pi.height == 0 || pi.width > 16384 || pi.height > 16384) {
    png_image_free(&pi);
    throw Error(path + ": PNG size " + std::to_string(pi.width) + "x" + std::to_string(pi.height) +
                " not supported");
  }
  pi.format = PNG_FORMAT_RGB;
  Image img(static_cast<int>(pi.width), static_cast<int>(pi.height));
  const png_color bg{255, 255, 255};  // transparent pixels are composed on white
  if (!png_image_finish_read(&pi, &bg, img.pixels.data(), 0, nullptr))
    throw Error(path + ": cannot read PNG: " + pi.message);
  return img;
}

}  // namespace ap
