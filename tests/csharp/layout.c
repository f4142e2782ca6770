/* The C API's struct layouts and enum values as the C compiler sees them, for the C# layout test
 * (LayoutTest.cs compares them with Marshal.SizeOf / Marshal.OffsetOf of bindings/csharp). Lines:
 *   size STRUCT BYTES | field STRUCT.FIELD OFFSET BYTES | value NAME N | const NAME N */
#include <avatarposer/avatarposer.h>
#include <stddef.h>
#include <stdio.h>

#define SIZE(T) printf("size %s %zu\n", #T, sizeof(T))
#define FIELD(T, F) printf("field %s.%s %zu %zu\n", #T, #F, offsetof(T, F), sizeof(((T*)0)->F))
#define VALUE(V) printf("value %s %d\n", #V, (int)(V))

int main(void) {
  SIZE(ap_tracker);
  FIELD(ap_tracker, position);
  FIELD(ap_tracker, rotation);
  FIELD(ap_tracker, valid);

  SIZE(ap_options);
  FIELD(ap_options, struct_size);
  FIELD(ap_options, model_fps);
  FIELD(ap_options, ik);
  FIELD(ap_options, ik_wrist_rotation);
  FIELD(ap_options, ease_s);
  FIELD(ap_options, reset_gap_s);
  FIELD(ap_options, smoothing);
  FIELD(ap_options, floor);
  FIELD(ap_options, floor_y);
  FIELD(ap_options, precision);

  SIZE(ap_pose);
  FIELD(ap_pose, time);
  FIELD(ap_pose, local_rotation);
  FIELD(ap_pose, global_rotation);
  FIELD(ap_pose, position);
  FIELD(ap_pose, root_translation);
  FIELD(ap_pose, tracking);

  SIZE(ap_calibration);
  FIELD(ap_calibration, struct_size);
  FIELD(ap_calibration, head_height);
  FIELD(ap_calibration, wrist_span);
  FIELD(ap_calibration, device_rotation);
  FIELD(ap_calibration, device_offset);

  SIZE(ap_ik);
  VALUE(AP_IK_OFF);
  VALUE(AP_IK_ANALYTIC);
  VALUE(AP_IK_ADAM);
  VALUE(AP_IK_LM);
  SIZE(ap_precision);
  VALUE(AP_PRECISION_AUTO);
  VALUE(AP_PRECISION_F32);
  VALUE(AP_PRECISION_BF16);
  VALUE(AP_PRECISION_INT8);
  SIZE(ap_coords);
  VALUE(AP_COORDS_SMPL);
  VALUE(AP_COORDS_OPENXR);
  VALUE(AP_COORDS_UNITY);
  SIZE(ap_tpose_state);
  VALUE(AP_TPOSE_NONE);
  VALUE(AP_TPOSE_CAPTURING);
  VALUE(AP_TPOSE_DONE);
  VALUE(AP_TPOSE_FAILED);

  printf("const AP_API_VERSION %d\n", AP_API_VERSION);
  printf("const AP_NUM_JOINTS %d\n", AP_NUM_JOINTS);
  return 0;
}
