// A compile-time stand-in for the part of Unity's API that bindings/unity/Runtime/AvatarPoserBody.cs
// uses (the signatures of UnityEngine 2021.2+, no behaviour), so that csharp_unity_package can
// compile the assembled package's Runtime folder with Mono's mcs as Unity would compile its
// .asmdef. It catches C# errors in the MonoBehaviour, not differences from Unity's behaviour.
using System;

namespace UnityEngine
{
    public class Object { public string name { get { return ""; } set { } } }
    public class Component : Object
    {
        public Transform transform { get { return null; } }
        public GameObject gameObject { get { return null; } }
        public T[] GetComponentsInChildren<T>(bool includeInactive) { return new T[0]; }
    }
    public class Behaviour : Component { public bool enabled { get; set; } }
    public class MonoBehaviour : Behaviour { }
    public sealed class GameObject : Object { public bool activeInHierarchy { get { return true; } } }
    public class Transform : Component
    {
        public Vector3 position { get; set; }
        public Quaternion rotation { get; set; }
        public Quaternion localRotation { get; set; }
        public Vector3 TransformPoint(Vector3 position) { return position; }
        public Vector3 InverseTransformPoint(Vector3 position) { return position; }
    }
    public struct Vector3
    {
        public float x, y, z;
        public Vector3(float x, float y, float z) { this.x = x; this.y = y; this.z = z; }
    }
    public struct Quaternion
    {
        public float x, y, z, w;
        public Quaternion(float x, float y, float z, float w) { this.x = x; this.y = y; this.z = z; this.w = w; }
        public static Quaternion identity { get { return new Quaternion(0, 0, 0, 1); } }
        public static Quaternion Inverse(Quaternion rotation) { return rotation; }
        public static Quaternion operator *(Quaternion lhs, Quaternion rhs) { return lhs; }
    }
    public struct Pose { public Vector3 position; public Quaternion rotation; } // to catch a clash with AvatarPoser.Pose
    public struct SkeletonBone { public string name; public Vector3 position; public Quaternion rotation; public Vector3 scale; }
    public struct HumanDescription { public SkeletonBone[] skeleton; }
    public class Avatar : Object
    {
        public bool isHuman { get { return true; } }
        public HumanDescription humanDescription { get { return new HumanDescription(); } }
    }
    public class Animator : Behaviour
    {
        public Avatar avatar { get; set; }
        public bool isHuman { get { return true; } }
        public Transform GetBoneTransform(HumanBodyBones humanBoneId) { return null; }
    }
    public enum HumanBodyBones
    {
        Hips = 0, LeftUpperLeg = 1, RightUpperLeg = 2, LeftLowerLeg = 3, RightLowerLeg = 4, LeftFoot = 5, RightFoot = 6,
        Spine = 7, Chest = 8, Neck = 9, Head = 10, LeftShoulder = 11, RightShoulder = 12, LeftUpperArm = 13,
        RightUpperArm = 14, LeftLowerArm = 15, RightLowerArm = 16, LeftHand = 17, RightHand = 18, LeftToes = 19,
        RightToes = 20, LeftEye = 21, RightEye = 22, Jaw = 23, UpperChest = 54, LastBone = 55,
    }
    public static class Application { public static string streamingAssetsPath { get { return ""; } } }
    public static class Time { public static double unscaledTimeAsDouble { get { return 0; } } }
    public static class Debug
    {
        public static void LogError(object message, Object context) { }
        public static void LogException(Exception exception, Object context) { }
    }
    [AttributeUsage(AttributeTargets.Field)]
    public class TooltipAttribute : Attribute { public TooltipAttribute(string tooltip) { } }
    [AttributeUsage(AttributeTargets.Class)]
    public sealed class DisallowMultipleComponent : Attribute { }
}
