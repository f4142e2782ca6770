// Many users on one model (ap_multi): each user's bodies are those an Engine of its own would
// give, and the network steps of all users with a frame due run together. No allocation per
// frame. One thread at a time per Multi.
using System;
using System.Runtime.InteropServices;

namespace AvatarPoser
{
    public sealed unsafe class Multi : IDisposable
    {
        readonly MultiHandle handle;
        Tracker[] converted; // Push's copy of trackers in another convention

        public Multi(string weightsPath, int maxUsers) : this(weightsPath, maxUsers, Options.Default()) { }

        public Multi(string weightsPath, int maxUsers, Options options)
        {
            if (weightsPath == null) throw new ArgumentNullException("weightsPath");
            byte[] error = new byte[1024];
            handle = NativeMethods.ap_multi_create(NativeMethods.Utf8(weightsPath), ref options, maxUsers,
                                                   error, (UIntPtr)error.Length);
            if (handle.IsInvalid) throw new AvatarPoserException(NativeMethods.Utf8(error));
            NumTrackers = NativeMethods.ap_multi_num_trackers(handle);
            MaxUsers = maxUsers;
            converted = new Tracker[0];
        }

        public int NumTrackers { get; private set; }

        /// <summary>Users are 0..MaxUsers-1.</summary>
        public int MaxUsers { get; private set; }

        public string LastError { get { return NativeMethods.Utf8(NativeMethods.ap_multi_last_error(Live())); } }

        /// <summary>One frame for each of users.Length distinct users: users[i] at timesS[i], its
        /// numTrackers trackers at trackers[i * numTrackers ...]. Returns the model frames
        /// produced in all.</summary>
        public int Push(ReadOnlySpan<int> users, ReadOnlySpan<double> timesS, ReadOnlySpan<Tracker> trackers,
                        int numTrackers, Coords coords = Coords.Smpl)
        {
            MultiHandle h = Live();
            if (timesS.Length != users.Length)
                throw new ArgumentException(users.Length + " users but " + timesS.Length + " times", "timesS");
            if (numTrackers < 0 || trackers.Length != users.Length * numTrackers)
                throw new ArgumentException(users.Length + " users of " + numTrackers + " trackers but " +
                                            trackers.Length + " trackers", "trackers");
            ReadOnlySpan<Tracker> input = Coordinates.ToApi(coords, trackers, ref converted);
            int n;
            fixed (int* u = &MemoryMarshal.GetReference(users))
            fixed (double* t = &MemoryMarshal.GetReference(timesS))
            fixed (Tracker* p = &MemoryMarshal.GetReference(input))
                n = NativeMethods.ap_multi_push(h, users.Length, u, t, p, numTrackers);
            if (n < 0) throw Error();
            return n;
        }

        /// <summary>User's latest body, in coords; false when it has none yet.</summary>
        public bool GetPose(int user, ref Pose pose, Coords coords = Coords.Smpl)
        {
            if (NativeMethods.ap_multi_get_pose(Live(), user, ref pose) != 0) return false;
            Coordinates.Convert(coords, ref pose);
            return true;
        }

        public void ResetUser(int user) { NativeMethods.ap_multi_reset_user(Live(), user); }

        public Calibration GetCalibration(int user)
        {
            Calibration c = Calibration.Default(); // the call reads its struct_size
            if (NativeMethods.ap_multi_get_calibration(Live(), CheckUser(user), ref c) != 0)
                throw new AvatarPoserException("ap_multi_get_calibration: refused a Calibration of " +
                                               c.StructSize + " bytes (a library of another API version?)");
            return c;
        }

        public void SetCalibration(int user, Calibration calibration)
        {
            if (NativeMethods.ap_multi_set_calibration(Live(), CheckUser(user), ref calibration) != 0) throw Error();
        }

        public void BeginTPose(int user, double seconds)
        {
            if (NativeMethods.ap_multi_begin_tpose(Live(), CheckUser(user), seconds) != 0) throw Error();
        }

        public TPoseState GetTPoseState(int user, out string message)
        {
            IntPtr m;
            TPoseState s = NativeMethods.ap_multi_tpose_state(Live(), user, out m);
            message = NativeMethods.Utf8(m);
            return s;
        }

        public void Dispose() { handle.Dispose(); }

        MultiHandle Live()
        {
            if (handle.IsClosed) throw new ObjectDisposedException("AvatarPoser.Multi");
            return handle;
        }

        // The library refuses a user out of range without a message of its own.
        int CheckUser(int user)
        {
            if (user < 0 || user >= MaxUsers)
                throw new ArgumentOutOfRangeException("user", "user " + user + " is not in 0.." + (MaxUsers - 1));
            return user;
        }

        AvatarPoserException Error() { return new AvatarPoserException(LastError); }
    }
}
