// The coordinate conventions (ap_coords) through the C API's own conversions, ap_convert_trackers
// and ap_convert_pose: each map is its own inverse, so one call converts into the API frame and
// out of it (docs/serve.md, "Coordinates"; Unity: p -> (-x, y, z), q -> (w, x, -y, -z)).
using System;

namespace AvatarPoser
{
    public static unsafe class Coordinates
    {
        /// <summary>Converts trackers in place between coords and the API frame.</summary>
        public static void Convert(Coords coords, Span<Tracker> trackers)
        {
            fixed (Tracker* p = &System.Runtime.InteropServices.MemoryMarshal.GetReference(trackers))
                if (NativeMethods.ap_convert_trackers(coords, p, trackers.Length) != 0)
                    throw new ArgumentException("ap_convert_trackers: unknown coords " + (int)coords, "coords");
        }

        /// <summary>Converts a body in place between the API frame and coords.</summary>
        public static void Convert(Coords coords, ref Pose pose)
        {
            if (NativeMethods.ap_convert_pose(coords, ref pose) != 0)
                throw new ArgumentException("ap_convert_pose: unknown coords " + (int)coords, "coords");
        }

        /// <summary>trackers in the API frame: themselves for Smpl, else converted into buffer
        /// (grown when too small, so a steady stream allocates nothing).</summary>
        internal static ReadOnlySpan<Tracker> ToApi(Coords coords, ReadOnlySpan<Tracker> trackers, ref Tracker[] buffer)
        {
            if (coords == Coords.Smpl) return trackers;
            if (buffer.Length < trackers.Length) buffer = new Tracker[trackers.Length];
            Span<Tracker> copy = new Span<Tracker>(buffer, 0, trackers.Length);
            trackers.CopyTo(copy);
            Convert(coords, copy);
            return copy;
        }
    }
}
