// P/Invoke declarations of the C API (include/avatarposer/avatarposer.h), one per function, in
// the header's order. "avatarposer" is libavatarposer.so on Linux (avatarposer.dll on Windows).
// Engine, Multi, Joints and Coordinates wrap them; nothing else calls them.
using System;
using System.Runtime.InteropServices;
using System.Text;

namespace AvatarPoser
{
    public static class Api
    {
        /// <summary>AP_API_VERSION of the header these declarations follow.</summary>
        public const int Version = 5;
    }

    internal static unsafe class NativeMethods
    {
        const string Lib = "avatarposer";

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_options_default(out Options options);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_calibration_default(out Calibration calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_calibration_xr_devices(out Calibration calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_calibration_xr_hands(out Calibration calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_calibration_set_stature(ref Calibration calibration, double statureM,
                                                            double armSpanM);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern EngineHandle ap_engine_create(byte[] weightsPath, ref Options options,
                                                           byte[] error, UIntPtr errorSize);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_engine_destroy(IntPtr engine);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_engine_num_trackers(EngineHandle engine);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_engine_push(EngineHandle engine, double timeS, Tracker* trackers,
                                                int numTrackers);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_engine_get_pose(EngineHandle engine, ref Pose pose);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_engine_reset(EngineHandle engine);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern IntPtr ap_engine_last_error(EngineHandle engine);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_engine_set_calibration(EngineHandle engine, ref Calibration calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl, EntryPoint = "ap_engine_set_calibration")]
        public static extern int ap_engine_clear_calibration(EngineHandle engine, IntPtr none);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_engine_get_calibration(EngineHandle engine, ref Calibration calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_engine_begin_tpose(EngineHandle engine, double seconds);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern TPoseState ap_engine_tpose_state(EngineHandle engine, out IntPtr message);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern MultiHandle ap_multi_create(byte[] weightsPath, ref Options options, int maxUsers,
                                                         byte[] error, UIntPtr errorSize);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_multi_destroy(IntPtr multi);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_multi_num_trackers(MultiHandle multi);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_multi_push(MultiHandle multi, int count, int* users, double* timesS,
                                               Tracker* trackers, int numTrackers);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_multi_get_pose(MultiHandle multi, int user, ref Pose pose);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern void ap_multi_reset_user(MultiHandle multi, int user);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern IntPtr ap_multi_last_error(MultiHandle multi);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_multi_set_calibration(MultiHandle multi, int user, ref Calibration calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_multi_get_calibration(MultiHandle multi, int user, ref Calibration calibration);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_multi_begin_tpose(MultiHandle multi, int user, double seconds);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern TPoseState ap_multi_tpose_state(MultiHandle multi, int user, out IntPtr message);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_convert_trackers(Coords coords, Tracker* trackers, int count);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_convert_pose(Coords coords, ref Pose pose);

        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern IntPtr ap_joint_name(int index);
        [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)]
        public static extern int ap_joint_parent(int index);

        /// <summary>A NUL-terminated UTF-8 string of the library ("" for NULL).</summary>
        public static string Utf8(IntPtr s)
        {
            if (s == IntPtr.Zero) return "";
            byte* p = (byte*)s;
            int n = 0;
            while (p[n] != 0) ++n;
            return Encoding.UTF8.GetString(p, n);
        }

        /// <summary>A string for the library: UTF-8, NUL-terminated.</summary>
        public static byte[] Utf8(string s)
        {
            byte[] b = new byte[Encoding.UTF8.GetByteCount(s) + 1];
            Encoding.UTF8.GetBytes(s, 0, s.Length, b, 0);
            return b;
        }

        /// <summary>The message a create call wrote into its error buffer.</summary>
        public static string Utf8(byte[] buffer)
        {
            int n = Array.IndexOf(buffer, (byte)0);
            return Encoding.UTF8.GetString(buffer, 0, n < 0 ? buffer.Length : n);
        }
    }
}
