// SafeHandles of ap_engine and ap_multi: the library object is destroyed exactly once (Dispose or
// the finalizer), and a call on a disposed handle throws ObjectDisposedException instead of
// passing a dangling pointer.
using System;
using System.Runtime.InteropServices;

namespace AvatarPoser
{
    internal sealed class EngineHandle : SafeHandle
    {
        EngineHandle() : base(IntPtr.Zero, true) { }
        public override bool IsInvalid { get { return handle == IntPtr.Zero; } }
        protected override bool ReleaseHandle()
        {
            NativeMethods.ap_engine_destroy(handle);
            return true;
        }
    }

    internal sealed class MultiHandle : SafeHandle
    {
        MultiHandle() : base(IntPtr.Zero, true) { }
        public override bool IsInvalid { get { return handle == IntPtr.Zero; } }
        protected override bool ReleaseHandle()
        {
            NativeMethods.ap_multi_destroy(handle);
            return true;
        }
    }
}
