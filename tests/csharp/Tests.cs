// Tests of the C# bindings (bindings/csharp) under Mono, one case per ctest (tests/csharp/
// CMakeLists.txt): AvatarPoserTests.exe CASE SOURCE_DIR DATA_DIR LAYOUT_PROGRAM. DATA_DIR holds
// what build.sh wrote with the native tool: take.csv (a CMU take's trackers, SMPL frame),
// take-unity.csv (the same in Unity's convention) and ref.csv (the native engine's joint
// positions per model frame). Exits 0 when every check of the case passed, 1 otherwise.
using System;
using System.Collections.Generic;
using System.Diagnostics;
using System.Globalization;
using System.IO;
using System.Linq;
using System.Reflection;
using System.Runtime.CompilerServices;
using System.Runtime.InteropServices;
using System.Text.RegularExpressions;
using AvatarPoser;

static class Tests
{
    static string source, data, layoutProgram, model;
    static int failures;

    static int Main(string[] args)
    {
        if (args.Length != 4)
        {
            Console.Error.WriteLine("usage: AvatarPoserTests.exe CASE SOURCE_DIR DATA_DIR LAYOUT_PROGRAM");
            return 2;
        }
        source = args[1];
        data = args[2];
        layoutProgram = args[3];
        model = Path.Combine(source, "models", "avatarposer.safetensors");
        var cases = new Dictionary<string, Action> {
            { "layout", Layout }, { "take", Take }, { "unity", Unity }, { "errors", Errors },
            { "calibration", CalibrationCalls }, { "multi", MultiUsers }, { "joints", JointTable },
            { "bones", BoneMap }, { "noalloc", NoAllocation },
        };
        Action run;
        if (!cases.TryGetValue(args[0], out run))
        {
            Console.Error.WriteLine("unknown case " + args[0] + "; cases: " + string.Join(", ", cases.Keys));
            return 2;
        }
        try
        {
            run();
        }
        catch (Exception e)
        {
            Fail("unexpected " + e);
        }
        Console.WriteLine(failures == 0 ? "csharp " + args[0] + ": ok" : "csharp " + args[0] + ": " + failures + " failed");
        return failures == 0 ? 0 : 1;
    }

    static void Fail(string what)
    {
        ++failures;
        Console.Error.WriteLine("FAIL: " + what);
    }

    static void Check(bool ok, string what)
    {
        if (!ok) Fail(what);
    }

    // Runs f, which must throw a T; returns it (null, and a failure, if it did not).
    static T Throws<T>(string what, Action f) where T : Exception
    {
        try
        {
            f();
        }
        catch (T e)
        {
            Console.WriteLine(what + ": " + typeof(T).Name + ": " + e.Message);
            return e;
        }
        catch (Exception e)
        {
            Fail(what + ": threw " + e.GetType().Name + " (" + e.Message + "), not " + typeof(T).Name);
            return null;
        }
        Fail(what + ": did not throw");
        return null;
    }

    // ---- layout: every struct's size, every field's offset and size, every enum value ----

    static readonly Dictionary<string, Type> structs = new Dictionary<string, Type> {
        { "ap_tracker", typeof(Tracker) }, { "ap_options", typeof(Options) }, { "ap_pose", typeof(Pose) },
        { "ap_calibration", typeof(Calibration) },
    };
    static readonly Dictionary<string, Type> enums = new Dictionary<string, Type> {
        { "ap_ik", typeof(Ik) }, { "ap_precision", typeof(Precision) }, { "ap_coords", typeof(Coords) },
        { "ap_tpose_state", typeof(TPoseState) },
    };

    // struct_size -> StructSize
    static string Pascal(string snake)
    {
        return string.Concat(snake.Split('_').Select(w => char.ToUpperInvariant(w[0]) + w.Substring(1)));
    }

    static int FieldSize(FieldInfo f)
    {
        var fixedBuffer = f.GetCustomAttribute<FixedBufferAttribute>();
        if (fixedBuffer != null) return fixedBuffer.Length * Marshal.SizeOf(fixedBuffer.ElementType);
        return Marshal.SizeOf(f.FieldType.IsEnum ? Enum.GetUnderlyingType(f.FieldType) : f.FieldType);
    }

    static void Layout()
    {
        var p = Process.Start(new ProcessStartInfo(layoutProgram) { UseShellExecute = false, RedirectStandardOutput = true });
        string[] lines = p.StandardOutput.ReadToEnd().Split(new[] { '\n' }, StringSplitOptions.RemoveEmptyEntries);
        p.WaitForExit();
        Check(p.ExitCode == 0 && lines.Length > 40, layoutProgram + " exited " + p.ExitCode + " after " + lines.Length + " lines");
        var seenFields = new HashSet<string>();
        var seenValues = new HashSet<string>();
        int compared = 0;
        foreach (string line in lines)
        {
            string[] w = line.Split(' ');
            int n = int.Parse(w[2], CultureInfo.InvariantCulture);
            if (w[0] == "size" && structs.ContainsKey(w[1]))
            {
                int cs = Marshal.SizeOf(structs[w[1]]);
                Check(cs == n, "sizeof(" + w[1] + ") = " + n + ", Marshal.SizeOf(" + structs[w[1]].Name + ") = " + cs);
            }
            else if (w[0] == "size" && enums.ContainsKey(w[1]))
            {
                int cs = Marshal.SizeOf(Enum.GetUnderlyingType(enums[w[1]]));
                Check(cs == n, "sizeof(" + w[1] + ") = " + n + ", C# " + enums[w[1]].Name + ": " + cs);
            }
            else if (w[0] == "field")
            {
                string[] sf = w[1].Split('.');
                Type t = structs[sf[0]];
                string name = Pascal(sf[1]);
                FieldInfo f = t.GetField(name);
                seenFields.Add(t.Name + "." + name);
                if (f == null)
                {
                    Fail(w[1] + ": " + t.Name + " has no field " + name);
                    continue;
                }
                int offset = (int)Marshal.OffsetOf(t, name);
                Check(offset == n, "offsetof(" + w[1] + ") = " + n + ", Marshal.OffsetOf = " + offset);
                int size = int.Parse(w[3], CultureInfo.InvariantCulture);
                Check(FieldSize(f) == size, "sizeof(" + w[1] + ") = " + size + ", C# field: " + FieldSize(f));
            }
            else if (w[0] == "value")
            {
                var e = enums.Values.Where(t => w[1].StartsWith(EnumPrefix(t))).Single();
                string member = w[1].Substring(EnumPrefix(e).Length).Replace("_", "");
                object v;
                try
                {
                    v = Enum.Parse(e, member, true);
                }
                catch (ArgumentException)
                {
                    Fail(w[1] + ": " + e.Name + " has no member " + member);
                    continue;
                }
                seenValues.Add(e.Name + "." + v);
                Check((int)v == n, w[1] + " = " + n + ", " + e.Name + "." + v + " = " + (int)v);
            }
            else if (w[0] == "const" && w[1] == "AP_NUM_JOINTS")
            {
                Check(Joints.Count == n, "AP_NUM_JOINTS = " + n + ", Joints.Count = " + Joints.Count);
            }
            else if (w[0] == "const" && w[1] == "AP_API_VERSION")
            {
                Check(Api.Version == n, "AP_API_VERSION = " + n + ", the bindings follow " + Api.Version);
            }
            else
            {
                continue;
            }
            ++compared;
        }
        // Nothing in C# that C does not have.
        foreach (Type t in structs.Values)
            foreach (FieldInfo f in t.GetFields(BindingFlags.Instance | BindingFlags.Public | BindingFlags.NonPublic))
                Check(seenFields.Contains(t.Name + "." + f.Name), t.Name + "." + f.Name + " is not a field of the C struct");
        foreach (Type e in enums.Values)
            foreach (object v in Enum.GetValues(e))
                Check(seenValues.Contains(e.Name + "." + v), e.Name + "." + v + " is not a value of the C enum");
        Console.WriteLine("compared " + compared + " sizes, offsets and values with " + layoutProgram);
    }

    static string EnumPrefix(Type e)
    {
        return e == typeof(Ik) ? "AP_IK_" : e == typeof(Precision) ? "AP_PRECISION_" : e == typeof(Coords) ? "AP_COORDS_" : "AP_TPOSE_";
    }

    // ---- a real take through the bindings, against the native tool's bodies ----

    struct Frame
    {
        public double Time;
        public Tracker[] Trackers;
    }

    static float F(string s) { return float.Parse(s, CultureInfo.InvariantCulture); }

    static List<Frame> ReadTake(string path)
    {
        var frames = new List<Frame>();
        foreach (string line in File.ReadLines(path).Skip(1))
        {
            string[] c = line.Split(',');
            var t = new Tracker[3];
            for (int i = 0; i < 3; ++i)
            {
                int k = 1 + 7 * i;
                t[i] = new Tracker(new Float3(F(c[k]), F(c[k + 1]), F(c[k + 2])),
                                   new Quat(F(c[k + 3]), F(c[k + 4]), F(c[k + 5]), F(c[k + 6])));
            }
            frames.Add(new Frame { Time = double.Parse(c[0], CultureInfo.InvariantCulture), Trackers = t });
        }
        return frames;
    }

    // ref.csv: per model frame, the time and 22 x, y, z.
    static List<double[]> ReadReference()
    {
        return File.ReadLines(Path.Combine(data, "ref.csv")).Skip(1)
            .Select(l => l.Split(',').Select(s => double.Parse(s, CultureInfo.InvariantCulture)).ToArray()).ToList();
    }

    // Pushes the take, collects each produced body's positions in coords (time, then 22 x, y, z).
    static List<double[]> RunTake(List<Frame> take, Coords coords)
    {
        var bodies = new List<double[]>();
        var pose = new Pose();
        using (var engine = new Engine(model))
        {
            Check(engine.NumTrackers == 3, "the shipped model takes " + engine.NumTrackers + " trackers");
            Check(!engine.GetPose(ref pose), "a pose before any frame");
            foreach (Frame f in take)
            {
                int n = engine.Push(f.Time, f.Trackers, coords);
                if (n == 0) continue;
                Check(n == 1, "one push made " + n + " model frames (the test compares one per push)");
                Check(engine.GetPose(ref pose, coords), "no pose after a model frame");
                var row = new double[1 + 3 * Joints.Count];
                row[0] = pose.Time;
                for (int j = 0; j < Joints.Count; ++j)
                {
                    Float3 p = pose.GetPosition(j);
                    row[1 + 3 * j] = p.X; row[2 + 3 * j] = p.Y; row[3 + 3 * j] = p.Z;
                }
                bodies.Add(row);
            }
        }
        return bodies;
    }

    // Float precision: the tool reads the CSV as doubles, the C API takes floats, and ref.csv
    // has 7 significant digits (measured: 1.2e-6 m at most on 01_01).
    const double Tolerance = 1e-5; // metres

    static void CompareBodies(List<double[]> got, List<double[]> want, string what)
    {
        Check(got.Count == want.Count && want.Count > 1000, what + ": " + got.Count + " bodies, the native engine " + want.Count);
        double worst = 0;
        int at = -1;
        for (int k = 0; k < Math.Min(got.Count, want.Count); ++k)
        {
            Check(Math.Abs(got[k][0] - want[k][0]) < 1e-5, what + ": body " + k + " at t = " + got[k][0] + ", native " + want[k][0]);
            for (int i = 1; i < want[k].Length; ++i)
            {
                double d = Math.Abs(got[k][i] - want[k][i]);
                if (!(d <= worst)) { worst = d; at = k; }
            }
        }
        Console.WriteLine(what + ": " + got.Count + " bodies, largest difference to the native engine " + worst.ToString("E2") + " m (body " + at + ")");
        Check(worst < Tolerance, what + ": a joint " + worst + " m from the native engine's (body " + at + ")");
    }

    static void Take()
    {
        CompareBodies(RunTake(ReadTake(Path.Combine(data, "take.csv")), Coords.Smpl), ReadReference(), "SMPL frame");
    }

    // ---- Unity's convention in and out through ap_convert_trackers / ap_convert_pose ----

    static void Unity()
    {
        // The tool's Unity-convention take in, bodies out in Unity's convention: the native bodies
        // mirrored in X (p -> (-x, y, z), docs/serve.md).
        List<double[]> want = ReadReference();
        foreach (double[] row in want)
            for (int j = 0; j < Joints.Count; ++j) row[1 + 3 * j] = -row[1 + 3 * j];
        List<Frame> take = ReadTake(Path.Combine(data, "take-unity.csv"));
        Tracker before = take[100].Trackers[1];
        CompareBodies(RunTake(take, Coords.Unity), want, "Unity convention");
        Check(Same(before, take[100].Trackers[1]), "Push(Coords.Unity) changed the caller's trackers");

        // The conversions themselves: Unity mirrors X, and each map is its own inverse.
        List<Frame> smpl = ReadTake(Path.Combine(data, "take.csv"));
        Tracker[] t = (Tracker[])smpl[100].Trackers.Clone();
        Coordinates.Convert(Coords.Unity, t);
        for (int i = 0; i < 3; ++i)
        {
            Float3 p = smpl[100].Trackers[i].GetPosition(), u = t[i].GetPosition();
            Quat q = smpl[100].Trackers[i].GetRotation(), r = t[i].GetRotation();
            Check(u.X == -p.X && u.Y == p.Y && u.Z == p.Z, "Unity position " + u + " of " + p);
            Check(r.W == q.W && r.X == q.X && r.Y == -q.Y && r.Z == -q.Z, "Unity rotation " + r + " of " + q);
            Tracker unityCsv = take[100].Trackers[i];
            Check(Near(u, unityCsv.GetPosition(), 1e-6f), "the tool's Unity tracker " + unityCsv.GetPosition() + ", the C API's " + u);
        }
        Coordinates.Convert(Coords.Unity, t);
        for (int i = 0; i < 3; ++i) Check(Same(t[i], smpl[100].Trackers[i]), "Unity twice is not the identity");

        // A body: positions mirrored, rotations mirrored, locals still compose to the globals.
        var pose = new Pose();
        using (var engine = new Engine(model))
        {
            foreach (Frame f in smpl.Take(400)) engine.Push(f.Time, f.Trackers);
            Check(engine.GetPose(ref pose), "no pose after 400 frames");
        }
        Pose unity = pose;
        Coordinates.Convert(Coords.Unity, ref unity);
        for (int j = 0; j < Joints.Count; ++j)
        {
            Float3 p = pose.GetPosition(j), u = unity.GetPosition(j);
            Quat q = pose.GetGlobalRotation(j), r = unity.GetGlobalRotation(j);
            Check(u.X == -p.X && u.Y == p.Y && u.Z == p.Z, Joints.Name(j) + ": Unity position " + u + " of " + p);
            Check(r.W == q.W && r.X == q.X && r.Y == -q.Y && r.Z == -q.Z, Joints.Name(j) + ": Unity rotation " + r + " of " + q);
            int parent = Joints.Parent(j);
            Quat composed = parent < 0 ? unity.GetLocalRotation(j) : Mul(unity.GetGlobalRotation(parent), unity.GetLocalRotation(j));
            Check(NearRotation(composed, r, 1e-4f), Joints.Name(j) + ": Unity local rotations compose to " + composed + ", global " + r);
        }
        Pose back = unity;
        Coordinates.Convert(Coords.Unity, ref back);
        Check(Bytes(back).SequenceEqual(Bytes(pose)), "a pose converted to Unity and back is not the same");
        Throws<ArgumentException>("unknown coords", () => Coordinates.Convert((Coords)7, t));
    }

    static bool Same(Tracker a, Tracker b)
    {
        return Near(a.GetPosition(), b.GetPosition(), 0) && a.GetRotation().Equals(b.GetRotation()) && a.Valid == b.Valid;
    }

    static bool Near(Float3 a, Float3 b, float eps)
    {
        return Math.Abs(a.X - b.X) <= eps && Math.Abs(a.Y - b.Y) <= eps && Math.Abs(a.Z - b.Z) <= eps;
    }

    static bool NearRotation(Quat a, Quat b, float eps)
    {
        float dot = a.W * b.W + a.X * b.X + a.Y * b.Y + a.Z * b.Z;
        return 1 - Math.Abs(dot) <= eps;
    }

    // Hamilton product, w first.
    static Quat Mul(Quat a, Quat b)
    {
        return new Quat(a.W * b.W - a.X * b.X - a.Y * b.Y - a.Z * b.Z, a.W * b.X + a.X * b.W + a.Y * b.Z - a.Z * b.Y,
                        a.W * b.Y - a.X * b.Z + a.Y * b.W + a.Z * b.X, a.W * b.Z + a.X * b.Y - a.Y * b.X + a.Z * b.W);
    }

    static unsafe byte[] Bytes(Pose p)
    {
        var b = new byte[sizeof(Pose)];
        Marshal.Copy((IntPtr)(&p), b, 0, b.Length);
        return b;
    }

    // ---- bad input: exceptions carrying the library's message ----

    static void Errors()
    {
        string missing = Path.Combine(data, "no-such-model.safetensors");
        var e = Throws<AvatarPoserException>("a missing weights file", () => new Engine(missing));
        Check(e != null && e.Message.Contains(missing), "the message does not name " + missing);
        var m = Throws<AvatarPoserException>("a missing weights file (Multi)", () => new Multi(missing, 2));
        Check(m != null && m.Message.Contains(missing), "the Multi message does not name " + missing);
        Options bad = Options.Default();
        bad.ModelFps = 0;
        e = Throws<AvatarPoserException>("model_fps 0", () => new Engine(model, bad));
        Check(e != null && e.Message.Contains("model_fps"), "the message does not name model_fps");
        bad = Options.Default();
        bad.StructSize = (UIntPtr)8;
        e = Throws<AvatarPoserException>("options.struct_size 8", () => new Engine(model, bad));
        Check(e != null && e.Message.Contains("struct_size"), "the message does not name struct_size");

        var engine = new Engine(model);
        var two = new Tracker[2];
        two[0] = two[1] = new Tracker(new Float3(0, 1.5f, 0), Quat.Identity);
        e = Throws<AvatarPoserException>("two trackers", () => engine.Push(0, two));
        Check(e != null && e.EngineError == engine.LastError && e.EngineError.Contains("3 trackers, got 2"),
              "the exception's message is not the engine's last error ('" + engine.LastError + "')");
        e = Throws<AvatarPoserException>("two trackers in Unity's convention", () => engine.Push(0, two, Coords.Unity));
        Check(e != null && e.Message.Contains("got 2"), "Unity push: not the engine's message");
        e = Throws<AvatarPoserException>("a T-pose of 0 s", () => engine.BeginTPose(0));
        Check(e != null && e.Message == engine.LastError && e.Message.Length > 0, "BeginTPose: not the engine's message");
        Calibration c = Calibration.Default();
        c.HeadHeight = 10;
        e = Throws<AvatarPoserException>("a head 10 m high", () => engine.Calibration = c);
        Check(e != null && e.Message == engine.LastError && e.Message.Contains("head height"), "SetCalibration: not the engine's message");
        c = Calibration.Default();
        Throws<ArgumentOutOfRangeException>("a stature of 5 m", () => c.SetStature(5, 0));
        Check(c.HeadHeight == 0, "a refused stature changed the calibration");
        Throws<ArgumentOutOfRangeException>("joint 22", () => Joints.Name(22));
        var pose = new Pose();
        Throws<ArgumentOutOfRangeException>("pose joint -1", () => pose.GetPosition(-1));

        engine.Dispose();
        engine.Dispose(); // twice is harmless
        Throws<ObjectDisposedException>("Push on a disposed engine", () => engine.Push(1, new Tracker[3]));
        Throws<ObjectDisposedException>("GetPose on a disposed engine", () => engine.GetPose(ref pose));
        Throws<ObjectDisposedException>("LastError of a disposed engine", () => { string s = engine.LastError; });

        using (var multi = new Multi(model, 2))
        {
            var users = new[] { 0, 5 };
            var times = new[] { 0.0, 0.0 };
            var six = new Tracker[6];
            for (int i = 0; i < 6; ++i) six[i] = new Tracker(new Float3(0, 1.5f, 0), Quat.Identity);
            e = Throws<AvatarPoserException>("user 5 of 2", () => multi.Push(users, times, six, 3));
            Check(e != null && e.Message == multi.LastError && e.Message.Length > 0, "Multi.Push: not the engine's message");
            Throws<ArgumentException>("two users, one time", () => multi.Push(users, new[] { 0.0 }, six, 3));
            Throws<ArgumentException>("two users, five trackers", () => multi.Push(users, times, six.Take(5).ToArray(), 3));
            e = Throws<AvatarPoserException>("Multi: two trackers per user", () => multi.Push(new[] { 0, 1 }, times, six.Take(4).ToArray(), 2));
            Check(e != null && e.Message == multi.LastError && e.Message.Contains("got 2"), "Multi.Push of 2 trackers: not the engine's message");
            Throws<ArgumentOutOfRangeException>("Multi: calibration of user 2 of 2", () => multi.SetCalibration(2, Calibration.Default()));
            Throws<ArgumentOutOfRangeException>("Multi: T-pose of user -1", () => multi.BeginTPose(-1, 1));
            Calibration far = Calibration.Default();
            far.WristSpan = 9;
            e = Throws<AvatarPoserException>("Multi: a wrist span of 9 m", () => multi.SetCalibration(1, far));
            Check(e != null && e.Message == multi.LastError && e.Message.Contains("ap_multi_set_calibration"), "Multi.SetCalibration: not the engine's message");
            multi.Dispose();
            Throws<ObjectDisposedException>("Push on a disposed Multi", () => multi.Push(users, times, six, 3));
        }
    }

    // ---- calibration calls ----

    static void CalibrationCalls()
    {
        Calibration none = Calibration.Default(), xr = Calibration.XrDevices(), hands = Calibration.XrHands();
        Check(none.StructSize == (UIntPtr)Marshal.SizeOf(typeof(Calibration)), "Calibration.Default's struct_size");
        for (int i = 0; i < 4; ++i)
        {
            Check(none.GetDeviceRotation(i).Equals(Quat.Identity), "default device rotation " + i);
            Check(Near(none.GetDeviceOffset(i), new Float3(0, 0, 0), 0), "default device offset " + i);
        }
        // docs/serve.md: the head joint 7 cm below and 9 cm behind the view, the wrists 10 cm from the grips.
        Check(Near(xr.GetDeviceOffset(0), new Float3(0, -0.07f, -0.09f), 1e-6f), "xr head offset " + xr.GetDeviceOffset(0));
        Check(Near(xr.GetDeviceOffset(1), new Float3(-0.10f, 0, 0), 1e-6f), "xr left wrist offset " + xr.GetDeviceOffset(1));
        Check(Near(xr.GetDeviceOffset(2), new Float3(0.10f, 0, 0), 1e-6f), "xr right wrist offset " + xr.GetDeviceOffset(2));
        Check(NearRotation(xr.GetDeviceRotation(2), new Quat(0.70710678f, 0, 0, 0.70710678f), 1e-6f), "xr right grip rotation " + xr.GetDeviceRotation(2));
        Check(Near(hands.GetDeviceOffset(1), new Float3(0, 0, 0), 0) && !hands.GetDeviceRotation(1).Equals(xr.GetDeviceRotation(1)),
              "xr hands: the wrists have no offset and their own rotations");
        xr.SetStature(1.80, 1.78);
        Check(xr.HeadHeight > 1.4 && xr.HeadHeight < 1.8 && xr.WristSpan > 1.2 && xr.WristSpan < 1.78,
              "stature 1.80 m, span 1.78 m: head " + xr.HeadHeight + " m, wrist span " + xr.WristSpan + " m");
        xr.SetDeviceOffset(3, new Float3(0, 0.05f, 0));

        using (var engine = new Engine(model))
        {
            Calibration got = engine.Calibration;
            Check(got.HeadHeight == 0 && got.GetDeviceOffset(0).Y == 0, "a new engine's calibration is not none");
            engine.Calibration = xr;
            got = engine.Calibration;
            Check(got.HeadHeight == xr.HeadHeight && got.WristSpan == xr.WristSpan && Near(got.GetDeviceOffset(0), xr.GetDeviceOffset(0), 0) &&
                  Near(got.GetDeviceOffset(3), xr.GetDeviceOffset(3), 0), "the calibration read back is not the one set");
            engine.ClearCalibration();
            Check(engine.Calibration.HeadHeight == 0, "ClearCalibration kept the size");

            // T-pose capture: frames over 0.5 s make no bodies, then a state and a message.
            string message;
            Check(engine.GetTPoseState(out message) == TPoseState.None, "a T-pose state before any capture");
            List<Frame> take = ReadTake(Path.Combine(data, "take.csv"));
            foreach (Frame f in take.Take(240)) engine.Push(f.Time, f.Trackers);
            engine.BeginTPose(0.5);
            Check(engine.GetTPoseState(out message) == TPoseState.Capturing, "not capturing after BeginTPose");
            int bodies = 0;
            double t0 = take[240].Time;
            foreach (Frame f in take.Skip(240).TakeWhile(f => f.Time < t0 + 0.45)) bodies += engine.Push(f.Time, f.Trackers);
            Check(bodies == 0, bodies + " bodies during the T-pose capture");
            foreach (Frame f in take.Skip(240).SkipWhile(f => f.Time < t0 + 0.45).Take(120)) engine.Push(f.Time, f.Trackers);
            TPoseState s = engine.GetTPoseState(out message);
            Console.WriteLine("T-pose capture on a walk: " + s + ": " + message);
            Check((s == TPoseState.Done || s == TPoseState.Failed) && message.Length > 0, "after the capture: " + s + " '" + message + "'");
        }
    }

    // ---- many users ----

    static void MultiUsers()
    {
        List<Frame> take = ReadTake(Path.Combine(data, "take.csv")).Take(600).ToList();
        var single = new Pose();
        var a = new Pose();
        var b = new Pose();
        using (var engine = new Engine(model))
        using (var multi = new Multi(model, 4))
        {
            Check(multi.NumTrackers == 3, "Multi.NumTrackers " + multi.NumTrackers);
            var users = new[] { 1, 3 };
            var times = new double[2];
            var trackers = new Tracker[6];
            Check(!multi.GetPose(1, ref a), "a pose before any frame");
            double worst = 0;
            foreach (Frame f in take)
            {
                times[0] = times[1] = f.Time;
                f.Trackers.CopyTo(trackers, 0);
                f.Trackers.CopyTo(trackers, 3);
                int n = multi.Push(users, times, trackers, 3);
                if (engine.Push(f.Time, f.Trackers) == 0) continue;
                Check(n == 2, "two users made " + n + " model frames");
                engine.GetPose(ref single);
                Check(multi.GetPose(1, ref a) && multi.GetPose(3, ref b), "no pose for a user");
                for (int j = 0; j < Joints.Count; ++j)
                {
                    Float3 s = single.GetPosition(j), pa = a.GetPosition(j), pb = b.GetPosition(j);
                    worst = Math.Max(worst, Math.Max(Math.Abs(s.X - pa.X) + Math.Abs(s.Y - pa.Y) + Math.Abs(s.Z - pa.Z),
                                                     Math.Abs(s.X - pb.X) + Math.Abs(s.Y - pb.Y) + Math.Abs(s.Z - pb.Z)));
                }
            }
            Console.WriteLine("Multi: two users against an Engine, largest difference " + worst + " m");
            Check(worst < 1e-5, "a Multi user's body is " + worst + " m from an Engine's");
            Check(!multi.GetPose(0, ref a), "user 0 pushed nothing but has a pose");
            multi.ResetUser(1);
            Calibration c = Calibration.XrDevices();
            multi.SetCalibration(3, c);
            Check(Near(multi.GetCalibration(3).GetDeviceOffset(0), c.GetDeviceOffset(0), 0), "user 3's calibration read back");
            multi.BeginTPose(3, 1.0);
            string message;
            Check(multi.GetTPoseState(3, out message) == TPoseState.Capturing && multi.GetTPoseState(1, out message) == TPoseState.None,
                  "T-pose states of users 3 and 1");
        }
    }

    // ---- joints and the humanoid bone map ----

    static void JointTable()
    {
        Check(Joints.Name(0) == "pelvis" && Joints.Name(15) == "head" && Joints.Name(21) == "right_wrist",
              "joint names " + Joints.Name(0) + ", " + Joints.Name(15) + ", " + Joints.Name(21));
        Check(Joints.Find("head") == 15 && Joints.Find("tail") == -1, "Joints.Find");
        Check(Joints.Parent(0) == -1, "the pelvis' parent " + Joints.Parent(0));
        for (int j = 1; j < Joints.Count; ++j)
            Check(Joints.Parent(j) >= 0 && Joints.Parent(j) < j, Joints.Name(j) + "'s parent " + Joints.Parent(j));
        Check(Joints.Name(Joints.Parent(Joints.Find("left_wrist"))) == "left_elbow", "left_wrist's parent");
    }

    static void BoneMap()
    {
        // serve's VMC map, read from its C++ source.
        string cc = File.ReadAllText(Path.Combine(source, "src", "serve", "osc_out.cc"));
        Match m = Regex.Match(cc, @"kVmcBoneNames\[22\]\s*=\s*\{([^}]*)\}");
        Check(m.Success, "no kVmcBoneNames in src/serve/osc_out.cc");
        string[] vmc = Regex.Matches(m.Groups[1].Value, "\"([A-Za-z]+)\"").Cast<Match>().Select(x => x.Groups[1].Value).ToArray();
        Check(vmc.Length == Joints.Count, vmc.Length + " names in kVmcBoneNames");
        for (int j = 0; j < Math.Min(vmc.Length, Joints.Count); ++j)
            Check(HumanoidBones.Name(j) == vmc[j], Joints.Name(j) + ": HumanoidBones " + HumanoidBones.Name(j) + ", serve's VMC " + vmc[j]);
        // Left joints on left bones, right on right, each bone once.
        for (int j = 0; j < Joints.Count; ++j)
        {
            string joint = Joints.Name(j), bone = HumanoidBones.Name(j);
            Check(joint.StartsWith("left_") == bone.StartsWith("Left") && joint.StartsWith("right_") == bone.StartsWith("Right"),
                  joint + " -> " + bone);
        }
        Check(Enumerable.Range(0, Joints.Count).Select(HumanoidBones.Name).Distinct().Count() == Joints.Count, "a bone twice");
    }

    // ---- no allocation per frame ----

    static void NoAllocation()
    {
        List<Frame> take = ReadTake(Path.Combine(data, "take-unity.csv")).Take(800).ToList();
        var pose = new Pose();
        using (var engine = new Engine(model))
        using (var multi = new Multi(model, 2))
        {
            var users = new[] { 0 };
            var times = new double[1];
            int k = 0;
            Action frame = () => {
                Frame f = take[k++];
                engine.Push(f.Time, f.Trackers, Coords.Unity);
                engine.GetPose(ref pose, Coords.Unity);
                times[0] = f.Time;
                multi.Push(users, times, f.Trackers, 3, Coords.Unity);
                multi.GetPose(0, ref pose, Coords.Unity);
            };
            for (int i = 0; i < 100; ++i) frame();
            long before = GC.GetAllocatedBytesForCurrentThread();
            for (int i = 0; i < 600; ++i) frame();
            long allocated = GC.GetAllocatedBytesForCurrentThread() - before;
            Console.WriteLine("600 frames (Engine and Multi, Unity's convention): " + allocated + " bytes allocated");
            Check(allocated == 0, allocated + " bytes allocated over 600 frames");
        }
    }
}
