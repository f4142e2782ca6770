// The viewer page writer; see viewer_page.h. The template's chunks come from the generated
// viewer_template.cc (viewer/embed.cmake); the page is the template with two markers replaced:
// AP_VIEWER_TITLE (HTML-escaped text) and AP_VIEWER_DATA (JSON, with <, > and & escaped so it
// cannot end its <script> element).
#include "viz/viewer_page.h"

#include <cmath>
#include <cstddef>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "io/export.h"

namespace ap {
namespace viewer_internal {
extern const char* const kTemplateChunks[];
extern const std::size_t kTemplateChunkCount;
}  // namespace viewer_internal

namespace {

using nlohmann::json;

constexpr const char* kDataMarker = "AP_VIEWER_DATA";
constexpr const char* kTitleMarker = "AP_VIEWER_TITLE";

double Round4(double v) { return std::round(v * 1e4) / 1e4; }

std::string EscapeHtml(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out.push_back(c);
    }
  }
  return out;
}

// JSON text that is safe inside <script type="application/json">: '<', '>' and '&' only occur
// inside JSON strings, where \u escapes mean the same characters.
std::string DumpForScript(const json& j) {
  const std::string text = j.dump(-1, ' ', /*ensure_ascii=*/true, json::error_handler_t::replace);
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    if (c == '<')
      out += "\\u003c";
    else if (c == '>')
      out += "\\u003e";
    else if (c == '&')
      out += "\\u0026";
    else
      out.push_back(c);
  }
  return out;
}

std::vector<double> Positions(const Motion& m, std::size_t frames) {
  std::vector<Mat3> rot;
  std::vector<Vec3> pos;
  m.GlobalPose(&rot, &pos);
  const std::size_t n = frames * static_cast<std::size_t>(m.num_joints());
  std::vector<double> out;
  out.reserve(n * 3);
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) out.push_back(Round4(pos[i][c]));
  return out;
}

std::string FillTemplate(const json& data, const ViewerPageOptions& o) {
  const std::string& tpl = ViewerTemplate();
  const std::size_t data_at = tpl.find(kDataMarker);
  if (data_at == std::string::npos)
    throw Error("viewer page: the compiled-in template has no " + std::string(kDataMarker) +
                " marker (rebuild viewer/dist/viewer-template.html with viewer/build.sh)");
  const std::size_t data_len = std::char_traits<char>::length(kDataMarker);
  const std::size_t title_at = tpl.find(kTitleMarker);
  const std::size_t title_len = std::char_traits<char>::length(kTitleMarker);
  // Both markers are located in the template first, so text put in cannot be taken for one.
  std::string page;
  if (title_at != std::string::npos && title_at < data_at) {
    page = tpl.substr(0, title_at) + EscapeHtml(o.title) +
           tpl.substr(title_at + title_len, data_at - title_at - title_len);
  } else {
    page = tpl.substr(0, data_at);
  }
  page += DumpForScript(data);
  page += tpl.substr(data_at + data_len);
  return page;
}

json CommonData(const ViewerPageOptions& o) {
  if (!(o.error_full_red_m > 0) || !std::isfinite(o.error_full_red_m))
    throw Error("viewer page: error_full_red_m must be positive");
  return {{"version", 1},
          {"title", o.title},
          {"side_by_side", o.side_by_side},
          {"error_full_red", o.error_full_red_m}};
}

}  // namespace

const std::string& ViewerTemplate() {
  static const std::string text = [] {
    std::string s;
    for (std::size_t i = 0; i < viewer_internal::kTemplateChunkCount; ++i)
      s += viewer_internal::kTemplateChunks[i];
    return s;
  }();
  return text;
}

std::vector<ViewerTracker> TrackersOfMotion(const Motion& m) {
  CheckMotion(m, "viewer trackers");
  if (!IsSmpl22Skeleton(m.skeleton))
    throw Error("viewer trackers: the motion must be on the SMPL-22 skeleton");
  std::vector<Mat3> rot;
  std::vector<Vec3> pos;
  m.GlobalPose(&rot, &pos);
  const int joints[3] = {smpl::kHead, smpl::kLeftWrist, smpl::kRightWrist};
  std::vector<ViewerTracker> out;
  for (int j : joints) {
    ViewerTracker t;
    t.name = m.skeleton.names[j];
    for (std::size_t f = 0; f < m.num_frames; ++f) {
      const std::size_t i = f * smpl::kNumJoints + j;
      t.positions.push_back(pos[i]);
      t.rotations.push_back(Quat(rot[i]).normalized());
    }
    out.push_back(std::move(t));
  }
  return out;
}

std::string FormatViewerPage(const Motion& pred, const Motion* gt_in,
                             const std::vector<ViewerTracker>& trackers,
                             const ViewerPageOptions& o) {
  CheckMotion(pred, "viewer page (prediction)");
  json data = CommonData(o);
  std::size_t frames = pred.num_frames;
  Motion gt_resampled;
  const Motion* gt = gt_in;
  if (gt) {
    CheckMotion(*gt, "viewer page (ground truth)");
    if (gt->num_joints() != pred.num_joints())
      throw Error("viewer page: the ground truth has " + std::to_string(gt->num_joints()) +
                  " joints, the prediction " + std::to_string(pred.num_joints()));
    if (std::abs(gt->fps - pred.fps) > 1e-6 * pred.fps) {
      gt_resampled = Resample(*gt, pred.fps);
      gt = &gt_resampled;
    }
    frames = std::min(frames, gt->num_frames);
  }
  json jtrackers = json::array();
  for (const ViewerTracker& t : trackers) {
    if (t.positions.size() < frames || t.rotations.size() < frames)
      throw Error("viewer page: tracker '" + t.name + "' has " +
                  std::to_string(t.positions.size()) + " positions and " +
                  std::to_string(t.rotations.size()) + " rotations for " + std::to_string(frames) +
                  " frames");
    std::vector<double> p, q;
    for (std::size_t f = 0; f < frames; ++f) {
      const Quat r = t.rotations[f].normalized();
      if (!t.positions[f].allFinite() || !r.coeffs().allFinite())
        throw Error("viewer page: tracker '" + t.name + "' frame " + std::to_string(f) +
                    " is not finite");
      for (int c = 0; c < 3; ++c) p.push_back(Round4(t.positions[f][c]));
      for (double v : {r.x(), r.y(), r.z(), r.w()}) q.push_back(Round4(v));
    }
    jtrackers.push_back({{"name", t.name}, {"pos", p}, {"quat", q}});
  }
  data["fps"] = pred.fps;
  data["frames"] = frames;
  data["names"] = pred.skeleton.names;
  data["parents"] = pred.skeleton.parents;
  data["pred"] = Positions(pred, frames);
  data["gt"] = gt ? json(Positions(*gt, frames)) : json(nullptr);
  data["trackers"] = std::move(jtrackers);
  return FillTemplate(data, o);
}

void WriteViewerPage(const std::string& path, const Motion& pred, const Motion* gt,
                     const std::vector<ViewerTracker>& trackers, const ViewerPageOptions& options) {
  std::string page;
  try {
    page = FormatViewerPage(pred, gt, trackers, options);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  WriteFileAtomic(path, page);
}

void WriteViewerPage(const std::string& path, const Motion& pred, const Motion* gt,
                     const std::vector<ViewerTracker>& trackers, const std::string& title) {
  ViewerPageOptions o;
  o.title = title;
  WriteViewerPage(path, pred, gt, trackers, o);
}

std::string FormatGltfViewerPage(const std::string& gltf_bytes, const ViewerPageOptions& o) {
  const bool glb = gltf_bytes.size() >= 12 && gltf_bytes.compare(0, 4, "glTF") == 0;
  const std::size_t first = gltf_bytes.find_first_not_of(" \t\r\n");
  const bool text = first != std::string::npos && gltf_bytes[first] == '{';
  if (!glb && !text)
    throw Error("viewer page: not a glTF file (neither a .glb's 'glTF' magic nor .gltf JSON)");
  json data = CommonData(o);
  data["glb"] = Base64(gltf_bytes);  // GLTFLoader.parse reads either
  return FillTemplate(data, o);
}

void WriteGltfViewerPage(const std::string& path, const std::string& gltf_bytes,
                         const ViewerPageOptions& options) {
  std::string page;
  try {
    page = FormatGltfViewerPage(gltf_bytes, options);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  WriteFileAtomic(path, page);
}

}  // namespace ap
