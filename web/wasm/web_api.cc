// What the ES module's JavaScript (avatarposer_api.js) needs besides the C API: the byte layout
// of the C API's structs in this build, and the network step's timing for bench.mjs.
#include <cstddef>
#include <exception>

#include "avatarposer/avatarposer.h"
#include "network_step.h"

extern "C" {

// sizeof and offsetof of the structs the module fills, in the order avatarposer_api.js reads
// them (its Layout).
const int* ap_web_layout() {
  static const int layout[] = {
      sizeof(ap_tracker),
      offsetof(ap_tracker, position),
      offsetof(ap_tracker, rotation),
      offsetof(ap_tracker, valid),
      sizeof(ap_options),
      offsetof(ap_options, model_fps),
      offsetof(ap_options, ik),
      offsetof(ap_options, ik_wrist_rotation),
      offsetof(ap_options, ease_s),
      offsetof(ap_options, reset_gap_s),
      offsetof(ap_options, smoothing),
      offsetof(ap_options, floor),
      offsetof(ap_options, floor_y),
      offsetof(ap_options, precision),
      sizeof(ap_pose),
      offsetof(ap_pose, time),
      offsetof(ap_pose, local_rotation),
      offsetof(ap_pose, global_rotation),
      offsetof(ap_pose, position),
      offsetof(ap_pose, root_translation),
      offsetof(ap_pose, tracking),
      sizeof(ap_calibration),
      offsetof(ap_calibration, head_height),
      offsetof(ap_calibration, wrist_span),
      offsetof(ap_calibration, device_rotation),
      offsetof(ap_calibration, device_offset),
  };
  return layout;
}

// Seconds per network step of the weights at weights_path (ap::web::TimeNetworkStep) at an
// ap_precision; -1 on any error.
double ap_web_time_network_step(const char* weights_path, int precision, int steps) {
  try {
    std::optional<ap::kernels::Precision> p;
    if (precision == AP_PRECISION_F32) p = ap::kernels::Precision::kF32;
    if (precision == AP_PRECISION_BF16) p = ap::kernels::Precision::kBF16;
    if (precision == AP_PRECISION_INT8) p = ap::kernels::Precision::kInt8;
    return ap::web::TimeNetworkStep(weights_path, p, steps);
  } catch (const std::exception&) {
    return -1;
  }
}

}  // extern "C"
