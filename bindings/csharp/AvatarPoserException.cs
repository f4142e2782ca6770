// The exception of every failed call: the C API's message (ap_engine_last_error, ap_multi_last_error
// or a create call's error buffer), which names the function and what is wrong.
using System;

namespace AvatarPoser
{
    public class AvatarPoserException : Exception
    {
        public AvatarPoserException(string engineError) : base(engineError)
        {
            EngineError = engineError;
        }

        /// <summary>The library's own message, as it gave it.</summary>
        public string EngineError { get; private set; }
    }
}
