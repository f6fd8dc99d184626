"""Exit codes of the ``gaitforge`` command, one meaning each."""
OK = 0
BAD_INPUT = 2          # malformed file, unknown character, impossible request
NOT_CONVERGED = 3      # the solver finished but the plan is not a converged plan (arrays still saved)
INTERRUPTED = 4        # Ctrl-C or --max-time: current state saved, marked interrupted
VERIFY_FAILED = 5      # a physics replay or residual check failed (verify), or play --sim's robot fell
HARDWARE_FAULT = 6     # servo bus fault during playback (torque disabled, log kept), or a bus too slow for
                       # the schedule's rate: the gait played in slow motion
PREFLIGHT_REFUSED = 7  # pre-flight checks refused to start playback
