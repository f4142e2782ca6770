// A small software renderer for looking at poses: one or more skeletons drawn orthographically in
// front, side and top views side by side (same scale in every view, auto-framed), with a ground
// grid, anti-aliased bones, per-skeleton colours, left/right tints, markers and a 5x7 bitmap font
// for labels; PNG output through libpng. Used by `avatarposer render` and by evaluation tools.
//
// Conventions (world: metres, +Y up, the body faces +Z, +X is the body's left, as in SMPL):
//   FRONT: the camera stands in front of the body and looks along -Z. World +X (the body's LEFT)
//          is on the image's RIGHT, as when you face a person. The view is labelled "FRONT".
//   SIDE:  the camera stands at the body's left (+X) and looks along -X; the body's front (+Z)
//          points to the image's LEFT. Labelled "SIDE (FROM LEFT)".
//   TOP:   the camera looks down along -Y; +X to the right, +Z (the body's front) to the image's
//          bottom, so it reads like a floor plan under the front view. Labelled "TOP".
// FRONT and SIDE may be tilted down by RenderOptions::elevation_deg so the ground grid shows
// as a plane (0 gives exact elevations: the y = ground plane becomes one image row).
// Bones of the body's left side are drawn lighter than the skeleton colour, right-side bones
// darker, centre bones in the colour itself, so a mirrored skeleton is visible at a glance.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/rotation.h"

namespace ap {

struct BvhFile;
struct Motion;
struct Skeleton;

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb& o) const { return r == o.r && g == o.g && b == o.b; }
  bool operator!=(const Rgb& o) const { return !(*this == o); }
};

// An 8-bit RGB image, rows top to bottom, 3 bytes per pixel.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> pixels;  // width * height * 3

  Image() = default;
  Image(int w, int h, Rgb fill = {});
  bool Contains(int x, int y) const { return x >= 0 && y >= 0 && x < width && y < height; }
  Rgb At(int x, int y) const;  // x, y must be inside
  void Set(int x, int y, Rgb c);
};

enum class View { kFront, kSide, kTop };
// "FRONT", "SIDE (FROM LEFT)", "TOP": the label drawn in the view.
std::string ViewName(View v);

struct RenderSkeleton {
  std::vector<Vec3> positions;  // world joint positions, metres
  std::vector<int> parents;     // -1 for a root; one per position
  // Per joint: -1 right, 0 centre, +1 left; the bone into joint j takes side[j]. Empty: all
  // centre (SidesFromNames fills it from joint names).
  std::vector<int> side;
  Rgb color{40, 100, 200};
  // Optional per-joint disc colours (e.g. errors, see ErrorColor); empty: the bone colours.
  std::vector<Rgb> joint_colors;
  bool draw_joints = true;
};

// Extra things to show: a small square at a position (e.g. a tracker), and when `rotation` is
// set, its axes as a triad (x red, y green, z blue) of length axis_length metres.
struct RenderMarker {
  Vec3 position = Vec3::Zero();
  Rgb color{0, 0, 0};
  std::optional<Mat3> rotation;
  double axis_length = 0.12;
  int size_px = 7;  // side of the square
};

struct RenderOptions {
  int view_width = 400, view_height = 400;  // pixels of one view
  std::vector<View> views = {View::kFront, View::kSide};
  std::string caption;          // drawn in a band above the views; empty: no band
  double elevation_deg = 12.0;  // downward tilt of FRONT and SIDE
  // Ground plane height. Unset: min(0, lowest joint over everything drawn), so a pose that
  // stands on y = 0 gets its grid at 0 and one whose feet are lower (SMPL's rest pose, at
  // about -1.14 m) gets it at its feet.
  std::optional<double> ground_y;
  double grid_cell = 0.5;  // metres
  bool draw_grid = true;
  double bone_radius_px = 2.5;
  double joint_radius_px = 4.0;
  int text_scale = 2;       // font pixels per glyph pixel (glyphs are 5x7)
  double margin_px = 24.0;  // free border inside each view around the framed points
  // Filmstrips: false frames all rows together (motion through space shows), true centres each
  // row on its own points (same scale in every row).
  bool recenter_each_row = false;
  Rgb background{250, 250, 250};
  Rgb grid_color{205, 205, 210};
  Rgb text_color{20, 20, 20};
};

// One image: the views side by side, left to right in options.views order, for the given
// skeletons and markers. Throws ap::Error on inconsistent input (parents/positions sizes,
// parent out of range, non-finite positions, no views, view size out of 16..4096).
Image RenderPose(const std::vector<RenderSkeleton>& skeletons, const RenderOptions& options,
                 const std::vector<RenderMarker>& markers = {});

// A filmstrip: one row of views per frame (rows[i] holds that frame's skeletons), each row
// labelled with row_labels[i] when given, all rows at one scale.
Image RenderFilmstrip(const std::vector<std::vector<RenderSkeleton>>& rows,
                      const RenderOptions& options, const std::vector<std::string>& row_labels = {},
                      const std::vector<std::vector<RenderMarker>>& row_markers = {});

// Side of each joint from its name: "left..."/"Left..."/"l_"/"..._L"/"...Left"/"lThigh"/
// "LHipJoint" -> +1, the same for right -> -1, else 0.
std::vector<int> SidesFromNames(const std::vector<std::string>& names);

// A skeleton's rest pose (sides from its names).
RenderSkeleton RenderSkeletonFromRest(const Skeleton& skel, Rgb color = {40, 100, 200});
// One frame of a motion (forward kinematics of that frame), positions multiplied by `scale`
// (e.g. 0.01 for centimetres). Throws ap::Error when frame >= num_frames.
RenderSkeleton RenderSkeletonFromMotion(const Motion& motion, std::size_t frame,
                                        Rgb color = {40, 100, 200}, double scale = 1.0);

// One frame of a BVH file with its End Sites as extra leaf joints, positions multiplied by
// `scale` (metres per file unit, GuessBvhUnit); a reference root (Skeleton::HasReferenceRoot)
// is left out. Throws ap::Error when frame >= the file's frames.
RenderSkeleton RenderSkeletonFromBvh(const BvhFile& bvh, std::size_t frame, double scale,
                                     Rgb color = {40, 100, 200});

// A prediction beside its ground truth (two motions of one skeleton, one frame rate) at
// `rows` frames spread over the take, one row each: the truth in orange, the prediction in
// blue with its joints coloured by their error (ErrorColor, full red at full_red_m), each row
// labelled with its frame and mean joint error. Throws ap::Error for different skeletons or
// no frame in common.
Image RenderComparisonFilmstrip(const Motion& pred, const Motion& gt, int rows,
                                const RenderOptions& options, double full_red_m = 0.10);

// Green (0) -> yellow -> red (>= max_value) for colouring errors.
Rgb ErrorColor(double value, double max_value);
// A distinct colour for skeleton i (blue, orange, green, purple, ...).
Rgb PaletteColor(int i);

// Draws text with the built-in 5x7 font (letters are upper-cased; unknown characters show as
// '?'); (x, y) is the top-left corner. Returns the width drawn in pixels.
int DrawText(Image* img, int x, int y, const std::string& text, Rgb color, int scale = 1);
int TextWidth(const std::string& text, int scale = 1);

// Drawing primitives, clipped to the image: an anti-aliased line `width` pixels thick with round
// ends, and a filled rectangle [x0, x1) x [y0, y1).
void DrawLine(Image* img, double ax, double ay, double bx, double by, double width, Rgb color);
void FillRect(Image* img, int x0, int y0, int x1, int y1, Rgb color);

// PNG output: written to a temporary file next to `path` and renamed over it, so a failed
// write leaves an existing file intact. Throws ap::Error("path: ...") on failure.
void WritePng(const std::string& path, const Image& img);
// Reads an 8-bit RGB(A)/grey PNG into RGB. Throws ap::Error("path: ...") on failure.
Image ReadPng(const std::string& path);

}  // namespace ap
