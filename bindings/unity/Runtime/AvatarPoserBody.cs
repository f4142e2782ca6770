// AvatarPoserBody: drives a Humanoid Animator from a headset and two controllers. Each frame it
// reads the three Transforms (Unity's XR rig gives them), pushes them in Unity's convention
// (Coords.Unity: the C API converts) and turns every mapped bone (HumanoidBones, serve's VMC map)
// to the body's global rotation. The only file that needs Unity's assemblies: everything else is
// the plain C# layer of bindings/csharp, tested under Mono (README.md).
using System;
using System.IO;
using UnityEngine;

namespace AvatarPoser.Unity
{
    [DisallowMultipleComponent]
    public sealed class AvatarPoserBody : MonoBehaviour
    {
        /// <summary>What the three Transforms are.</summary>
        public enum Devices
        {
            XrControllers, // the headset's view pose and the controllers' grip poses (Calibration.XrDevices)
            XrHands,       // the headset and tracked hands' wrist joints (Calibration.XrHands)
            Joints,        // the head and wrist joints of an SMPL-sized body (Calibration.Default)
        }

        [Tooltip("The weights file: a path relative to StreamingAssets, or an absolute one")]
        public string weightsFile = "avatarposer.safetensors";

        [Tooltip("The XR rig's tracking space (XR Origin's Camera Offset): poses are read in it, the body " +
                 "placed in it, its floor at y = 0. None: world space")]
        public Transform trackingSpace;

        public Transform head;
        public Transform leftController;
        public Transform rightController;

        [Tooltip("A Humanoid avatar; its Avatar's T-pose is the rest pose the body is measured from")]
        public Animator avatar;

        public Devices devices = Devices.XrControllers;

        [Tooltip("The user's standing height in metres; 0: unknown (an SMPL-sized body, head joint at 1.5 m)")]
        public float userHeight;

        [Tooltip("The user's fingertip-to-fingertip arm span in metres; 0: from the height")]
        public float userArmSpan;

        [Tooltip("Keep the feet at or above the tracking space's floor (y = 0) with a leg IK")]
        public bool keepFeetOnFloor;

        [Tooltip("Also move the Hips to the body's pelvis (else only rotations are set)")]
        public bool placeHips = true;

        Engine engine;
        readonly Tracker[] trackers = new Tracker[3];
        Pose pose;
        readonly Transform[] bones = new Transform[Joints.Count];
        readonly Quaternion[] rest = new Quaternion[Joints.Count]; // each bone's T-pose rotation in the avatar's frame

        void OnEnable()
        {
            if (avatar == null || !avatar.isHuman)
            {
                Debug.LogError("AvatarPoserBody: avatar needs a Humanoid Animator", this);
                enabled = false;
                return;
            }
            try
            {
                string path = Path.IsPathRooted(weightsFile) ? weightsFile
                                                             : Path.Combine(Application.streamingAssetsPath, weightsFile);
                Calibration calibration = devices == Devices.XrControllers ? Calibration.XrDevices()
                                          : devices == Devices.XrHands ? Calibration.XrHands()
                                          : Calibration.Default();
                if (userHeight > 0) calibration.SetStature(userHeight, userArmSpan);
                Options options = Options.Default();
                options.Floor = keepFeetOnFloor ? 1 : 0;
                engine = new Engine(path, options);
                engine.Calibration = calibration;
            }
            catch (Exception e) // AvatarPoserException, a bad height, or no native library
            {
                Debug.LogException(e, this);
                enabled = false;
                return;
            }
            CaptureRest();
        }

        void OnDisable()
        {
            if (engine != null) engine.Dispose();
            engine = null;
        }

        void LateUpdate()
        {
            Read(0, head);
            Read(1, leftController);
            Read(2, rightController);
            engine.Push(Time.unscaledTimeAsDouble, trackers, Coords.Unity);
            if (!engine.GetPose(ref pose, Coords.Unity)) return;
            Quaternion space = trackingSpace != null ? trackingSpace.rotation : Quaternion.identity;
            for (int j = 0; j < Joints.Count; ++j)
            {
                if (bones[j] == null) continue;
                Quat g = pose.GetGlobalRotation(j);
                bones[j].rotation = space * new Quaternion(g.X, g.Y, g.Z, g.W) * rest[j];
            }
            if (placeHips && bones[0] != null)
            {
                Float3 p = pose.GetPosition(0);
                Vector3 pelvis = new Vector3(p.X, p.Y, p.Z);
                bones[0].position = trackingSpace != null ? trackingSpace.TransformPoint(pelvis) : pelvis;
            }
        }

        /// <summary>Starts a T-pose capture: for the next seconds the user stands upright, arms
        /// straight out, palms down; then the devices and the user's size are measured.</summary>
        public void BeginTPose(float seconds)
        {
            engine.BeginTPose(seconds);
        }

        public TPoseState GetTPoseState(out string message)
        {
            return engine.GetTPoseState(out message);
        }

        // A tracker from a Transform in the tracking space; a missing or inactive one is lost.
        void Read(int i, Transform t)
        {
            if (t == null || !t.gameObject.activeInHierarchy)
            {
                trackers[i].Valid = 0;
                return;
            }
            Vector3 p = trackingSpace != null ? trackingSpace.InverseTransformPoint(t.position) : t.position;
            Quaternion q = trackingSpace != null ? Quaternion.Inverse(trackingSpace.rotation) * t.rotation : t.rotation;
            trackers[i].Set(new Float3(p.x, p.y, p.z), new Quat(q.w, q.x, q.y, q.z));
        }

        // SMPL's identity rotations are a T-pose facing +Z: puts the avatar in its Avatar's T-pose
        // and keeps each bone's rotation relative to the avatar's root.
        void CaptureRest()
        {
            Transform root = avatar.transform;
            Transform[] all = root.GetComponentsInChildren<Transform>(true);
            foreach (SkeletonBone b in avatar.avatar.humanDescription.skeleton)
            {
                foreach (Transform t in all)
                {
                    if (t == root || t.name != b.name) continue;
                    t.localRotation = b.rotation;
                    break;
                }
            }
            Quaternion rootInverse = Quaternion.Inverse(root.rotation);
            for (int j = 0; j < Joints.Count; ++j)
            {
                var bone = (HumanBodyBones)Enum.Parse(typeof(HumanBodyBones), HumanoidBones.Name(j));
                bones[j] = avatar.GetBoneTransform(bone); // null for an optional bone the avatar lacks
                rest[j] = bones[j] != null ? rootInverse * bones[j].rotation : Quaternion.identity;
            }
        }
    }
}
