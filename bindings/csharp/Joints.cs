// The 22 SMPL joints of a Pose: names and parents from the C API (ap_joint_name, ap_joint_parent),
// read once.
using System;

namespace AvatarPoser
{
    public static class Joints
    {
        /// <summary>AP_NUM_JOINTS.</summary>
        public const int Count = 22;

        static readonly string[] names = ReadNames();
        static readonly int[] parents = ReadParents();

        /// <summary>"pelvis", ..., "right_wrist".</summary>
        public static string Name(int joint) { return names[Check(joint)]; }

        /// <summary>The parent joint; -1 for the pelvis.</summary>
        public static int Parent(int joint) { return parents[Check(joint)]; }

        /// <summary>The joint of a name, or -1.</summary>
        public static int Find(string name) { return Array.IndexOf(names, name); }

        internal static int Check(int joint)
        {
            if (joint < 0 || joint >= Count)
                throw new ArgumentOutOfRangeException("joint", "joint " + joint + " is not in 0.." + (Count - 1));
            return joint;
        }

        static string[] ReadNames()
        {
            string[] n = new string[Count];
            for (int j = 0; j < Count; ++j) n[j] = NativeMethods.Utf8(NativeMethods.ap_joint_name(j));
            return n;
        }

        static int[] ReadParents()
        {
            int[] p = new int[Count];
            for (int j = 0; j < Count; ++j) p[j] = NativeMethods.ap_joint_parent(j);
            return p;
        }
    }
}
