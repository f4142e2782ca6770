// One user's pose engine (ap_engine): push the trackers each frame, read the body back. No
// allocation per frame: Push takes a span of trackers (converted from another convention in a
// buffer of the engine's own), GetPose fills the caller's Pose. One thread at a time per Engine.
using System;
using System.Runtime.InteropServices;

namespace AvatarPoser
{
    public sealed unsafe class Engine : IDisposable
    {
        readonly EngineHandle handle;
        Tracker[] converted; // Push's copy of trackers in another convention

        /// <summary>Loads a weights file (models/avatarposer.safetensors). Throws
        /// AvatarPoserException with the library's reason when it cannot.</summary>
        public Engine(string weightsPath) : this(weightsPath, Options.Default()) { }

        public Engine(string weightsPath, Options options)
        {
            if (weightsPath == null) throw new ArgumentNullException("weightsPath");
            byte[] error = new byte[1024];
            handle = NativeMethods.ap_engine_create(NativeMethods.Utf8(weightsPath), ref options, error,
                                                    (UIntPtr)error.Length);
            if (handle.IsInvalid) throw new AvatarPoserException(NativeMethods.Utf8(error));
            NumTrackers = NativeMethods.ap_engine_num_trackers(handle);
            converted = new Tracker[NumTrackers];
        }

        /// <summary>The trackers the model takes (3: head, left and right wrist; 4: and pelvis).</summary>
        public int NumTrackers { get; private set; }

        /// <summary>The message of the last failed call ("" when none).</summary>
        public string LastError { get { return NativeMethods.Utf8(NativeMethods.ap_engine_last_error(Live())); } }

        /// <summary>Pushes one frame at timeS (seconds, increasing), trackers in the convention
        /// coords. Returns the model frames it produced (0 when none was due).</summary>
        public int Push(double timeS, ReadOnlySpan<Tracker> trackers, Coords coords = Coords.Smpl)
        {
            EngineHandle h = Live();
            ReadOnlySpan<Tracker> input = Coordinates.ToApi(coords, trackers, ref converted);
            int n;
            fixed (Tracker* p = &MemoryMarshal.GetReference(input))
                n = NativeMethods.ap_engine_push(h, timeS, p, input.Length);
            if (n < 0) throw Error();
            return n;
        }

        /// <summary>The latest body, in the convention coords. Returns false when no frame has
        /// been produced yet (pose is then unchanged).</summary>
        public bool GetPose(ref Pose pose, Coords coords = Coords.Smpl)
        {
            if (NativeMethods.ap_engine_get_pose(Live(), ref pose) != 0) return false;
            Coordinates.Convert(coords, ref pose);
            return true;
        }

        /// <summary>Starts a new stream (the next frames use growing windows).</summary>
        public void Reset() { NativeMethods.ap_engine_reset(Live()); }

        /// <summary>The calibration in use (a T-pose capture's result included); setting it
        /// restarts the stream and throws for values out of range.</summary>
        public Calibration Calibration
        {
            get
            {
                Calibration c = Calibration.Default(); // the call reads its struct_size
                if (NativeMethods.ap_engine_get_calibration(Live(), ref c) != 0)
                    throw new AvatarPoserException("ap_engine_get_calibration: refused a Calibration of " +
                                                   c.StructSize + " bytes (a library of another API version?)");
                return c;
            }
            set
            {
                if (NativeMethods.ap_engine_set_calibration(Live(), ref value) != 0) throw Error();
            }
        }

        /// <summary>No calibration: the trackers are the joints of an SMPL-sized body.</summary>
        public void ClearCalibration()
        {
            if (NativeMethods.ap_engine_clear_calibration(Live(), IntPtr.Zero) != 0) throw Error();
        }

        /// <summary>T-pose capture over the next seconds of pushed frames (the user upright, arms
        /// out, palms down); see TPoseState.</summary>
        public void BeginTPose(double seconds)
        {
            if (NativeMethods.ap_engine_begin_tpose(Live(), seconds) != 0) throw Error();
        }

        /// <summary>The capture's state; message gets what was measured or why it failed.</summary>
        public TPoseState GetTPoseState(out string message)
        {
            IntPtr m;
            TPoseState s = NativeMethods.ap_engine_tpose_state(Live(), out m);
            message = NativeMethods.Utf8(m);
            return s;
        }

        public void Dispose() { handle.Dispose(); }

        EngineHandle Live()
        {
            if (handle.IsClosed) throw new ObjectDisposedException("AvatarPoser.Engine");
            return handle;
        }

        AvatarPoserException Error() { return new AvatarPoserException(LastError); }
    }
}
