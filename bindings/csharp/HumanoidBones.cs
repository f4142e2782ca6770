// The Unity humanoid bone (HumanBodyBones name) of each SMPL joint, in joint order. The same map
// as serve's VMC output, whose C++ copy is kVmcBoneNames in src/serve/osc_out.cc (docs/serve.md,
// "VMC protocol"); tests/csharp checks that the two agree. SMPL's rest pose (a T-pose facing +Z,
// identity rotations) is a normalised humanoid's T-pose once converted with Coords.Unity.
namespace AvatarPoser
{
    public static class HumanoidBones
    {
        static readonly string[] names = {
            "Hips", "LeftUpperLeg", "RightUpperLeg", "Spine", "LeftLowerLeg", "RightLowerLeg",
            "Chest", "LeftFoot", "RightFoot", "UpperChest", "LeftToes", "RightToes",
            "Neck", "LeftShoulder", "RightShoulder", "Head", "LeftUpperArm", "RightUpperArm",
            "LeftLowerArm", "RightLowerArm", "LeftHand", "RightHand",
        };

        /// <summary>The HumanBodyBones name of SMPL joint (0..21).</summary>
        public static string Name(int joint) { return names[Joints.Check(joint)]; }
    }
}
