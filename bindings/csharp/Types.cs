// The C API's structs and enums (include/avatarposer/avatarposer.h) as blittable C# types of the
// same layout: fixed buffers for the C arrays, so a struct passes to the library by pointer with
// no marshalling or allocation. tests/csharp checks every size, offset and enum value against C.
using System;
using System.Runtime.InteropServices;

namespace AvatarPoser
{
    /// <summary>A position (metres) or a vector.</summary>
    [Serializable]
    public struct Float3
    {
        public float X, Y, Z;
        public Float3(float x, float y, float z) { X = x; Y = y; Z = z; }
        public override string ToString() { return "(" + X + ", " + Y + ", " + Z + ")"; }
    }

    /// <summary>A rotation as a unit quaternion, w first as in the C API.</summary>
    [Serializable]
    public struct Quat
    {
        public float W, X, Y, Z;
        public Quat(float w, float x, float y, float z) { W = w; X = x; Y = y; Z = z; }
        public static Quat Identity { get { return new Quat(1, 0, 0, 0); } }
        public override string ToString() { return "(" + W + ", " + X + ", " + Y + ", " + Z + ")"; }
    }

    /// <summary>ap_ik: the IK step that puts the hands on the controllers.</summary>
    public enum Ik { Off = 0, Analytic = 1, Adam = 2, Lm = 3 }

    /// <summary>ap_precision: the network's matrix products (docs/runtime.md, "Precisions").</summary>
    public enum Precision { Auto = 0, F32 = 1, Bf16 = 2, Int8 = 3 }

    /// <summary>ap_coords: the convention of the poses going in and coming out. Smpl is the API
    /// frame (right-handed, +Y up, a body at rest faces +Z); OpenXr is right-handed, -Z forward;
    /// Unity is left-handed, +Z forward, +X right.</summary>
    public enum Coords { Smpl = 0, OpenXr = 1, Unity = 2 }

    /// <summary>ap_tpose_state: a T-pose capture's progress.</summary>
    public enum TPoseState { None = 0, Capturing = 1, Done = 2, Failed = 3 }

    /// <summary>ap_tracker: one device's pose. Order: head, left wrist, right wrist (then pelvis
    /// for a four-input model).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct Tracker
    {
        public fixed float Position[3];
        public fixed float Rotation[4]; // w, x, y, z; normalised by the engine
        public int Valid;               // 0 when the device lost tracking: its last pose is held

        public Tracker(Float3 position, Quat rotation, bool valid = true) : this()
        {
            Set(position, rotation, valid);
        }

        public void Set(Float3 position, Quat rotation, bool valid = true)
        {
            fixed (float* p = Position, r = Rotation)
            {
                p[0] = position.X; p[1] = position.Y; p[2] = position.Z;
                r[0] = rotation.W; r[1] = rotation.X; r[2] = rotation.Y; r[3] = rotation.Z;
            }
            Valid = valid ? 1 : 0;
        }

        public Float3 GetPosition()
        {
            fixed (float* p = Position) return new Float3(p[0], p[1], p[2]);
        }

        public Quat GetRotation()
        {
            fixed (float* r = Rotation) return new Quat(r[0], r[1], r[2], r[3]);
        }
    }

    /// <summary>ap_options: set from <see cref="Default"/> (which fills StructSize), then change
    /// fields.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct Options
    {
        public UIntPtr StructSize;   // sizeof(ap_options)
        public double ModelFps;      // 60, in [1, 1000]
        public Ik Ik;                // Analytic
        public int IkWristRotation;  // 0; 1: the hands take the tracked wrist orientations
        public double EaseS;         // 0.25: a tracker that comes back is blended in over this time
        public double ResetGapS;     // 2.0: no input for longer restarts the stream
        public int Smoothing;        // 1: the weights file's own output filter; 0: none
        public int Floor;            // 0; 1: feet kept at or above FloorY; 2: and held where they stand
        public double FloorY;        // 0: the floor's height in the input frame
        public Precision Precision;  // Auto

        public static Options Default()
        {
            Options o;
            NativeMethods.ap_options_default(out o);
            return o;
        }
    }

    /// <summary>ap_pose: the body, 22 SMPL joints (<see cref="Joints"/>). Read it with the
    /// accessors; a Pose is about 1 KB, so keep one and fill it with Engine.GetPose(ref).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct Pose
    {
        public double Time;
        public fixed float LocalRotation[Joints.Count * 4];  // w, x, y, z; [0] is the pelvis' global orientation
        public fixed float GlobalRotation[Joints.Count * 4]; // w, x, y, z
        public fixed float Position[Joints.Count * 3];       // joint world positions
        public fixed float RootTranslation[3];               // SMPL "trans": pelvis = trans + rest pelvis
        public int Tracking;                                 // 0 while a tracker is held or easing back

        public Float3 GetPosition(int joint)
        {
            int i = 3 * Joints.Check(joint);
            fixed (float* p = Position) return new Float3(p[i], p[i + 1], p[i + 2]);
        }

        public Quat GetLocalRotation(int joint)
        {
            int i = 4 * Joints.Check(joint);
            fixed (float* q = LocalRotation) return new Quat(q[i], q[i + 1], q[i + 2], q[i + 3]);
        }

        public Quat GetGlobalRotation(int joint)
        {
            int i = 4 * Joints.Check(joint);
            fixed (float* q = GlobalRotation) return new Quat(q[i], q[i + 1], q[i + 2], q[i + 3]);
        }

        public Float3 GetRootTranslation()
        {
            fixed (float* p = RootTranslation) return new Float3(p[0], p[1], p[2]);
        }
    }

    /// <summary>ap_calibration: how the trackers relate to the user's body (README, "The C API",
    /// Calibration). Start from <see cref="Default"/>, <see cref="XrDevices"/> or
    /// <see cref="XrHands"/>.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct Calibration
    {
        public UIntPtr StructSize;          // sizeof(ap_calibration)
        public double HeadHeight;           // the head joint's height above the floor, m; 0: unknown
        public double WristSpan;            // wrist to wrist in a T-pose, m; 0: scales with the height
        public fixed float DeviceRotation[4 * 4]; // per tracker: w, x, y, z
        public fixed float DeviceOffset[4 * 3];   // per tracker: in the joint's frame, metres

        /// <summary>None: the trackers are the joints of an SMPL-sized body.</summary>
        public static Calibration Default()
        {
            Calibration c;
            NativeMethods.ap_calibration_default(out c);
            return c;
        }

        /// <summary>An OpenXR (or Unity XR) headset's view pose and controller grip poses.</summary>
        public static Calibration XrDevices()
        {
            Calibration c;
            NativeMethods.ap_calibration_xr_devices(out c);
            return c;
        }

        /// <summary>The same headset with tracked hands (the hand joint "wrist" poses).</summary>
        public static Calibration XrHands()
        {
            Calibration c;
            NativeMethods.ap_calibration_xr_hands(out c);
            return c;
        }

        /// <summary>Sets the user's size from a standing height and a fingertip-to-fingertip arm
        /// span (0: unknown). Throws for a height outside (0.5, 3) m or a span outside
        /// (0.5, 3.5) m, changing nothing.</summary>
        public void SetStature(double statureM, double armSpanM)
        {
            if (NativeMethods.ap_calibration_set_stature(ref this, statureM, armSpanM) != 0)
                throw new ArgumentOutOfRangeException("statureM",
                    "ap_calibration_set_stature: a height of " + statureM + " m or an arm span of " +
                    armSpanM + " m is out of range (height in (0.5, 3) m, span in (0.5, 3.5) m or 0)");
        }

        public Quat GetDeviceRotation(int tracker)
        {
            int i = 4 * CheckTracker(tracker);
            fixed (float* q = DeviceRotation) return new Quat(q[i], q[i + 1], q[i + 2], q[i + 3]);
        }

        public void SetDeviceRotation(int tracker, Quat rotation)
        {
            int i = 4 * CheckTracker(tracker);
            fixed (float* q = DeviceRotation)
            {
                q[i] = rotation.W; q[i + 1] = rotation.X; q[i + 2] = rotation.Y; q[i + 3] = rotation.Z;
            }
        }

        public Float3 GetDeviceOffset(int tracker)
        {
            int i = 3 * CheckTracker(tracker);
            fixed (float* p = DeviceOffset) return new Float3(p[i], p[i + 1], p[i + 2]);
        }

        public void SetDeviceOffset(int tracker, Float3 offset)
        {
            int i = 3 * CheckTracker(tracker);
            fixed (float* p = DeviceOffset) { p[i] = offset.X; p[i + 1] = offset.Y; p[i + 2] = offset.Z; }
        }

        static int CheckTracker(int tracker)
        {
            if (tracker < 0 || tracker >= 4)
                throw new ArgumentOutOfRangeException("tracker", "tracker " + tracker + " is not in 0..3");
            return tracker;
        }
    }
}
