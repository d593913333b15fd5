"""Every exit status of the project's processes, in one place (the command line's, a service's, `status`'s).

docs/usage.md says what each means to a user; the values follow the shell's conventions where there is one
(128 + the signal for a process ended by it).
"""
OK = 0
STALE = 1             # `sphfsi status`: run.json says running but its coupler is gone
BAD_INPUT = 2         # one line naming the file, the key, the value and what is allowed; nothing started or written
RUN_FAILED = 3        # the physics or the coupling went unstable (the message says where and why)
PARTICIPANT_LOST = 4  # a service or the FMU failed or went away: the infrastructure, not the physics
BIND_FAILED = 4       # a service that cannot bind its endpoint (the launcher then tries another port)
OUTPUT_FAILED = 5     # an output file could not be written (disk full, removed, not writable, I/O error)
INTERRUPTED = 130     # 128 + SIGINT (Ctrl-C)
BROKEN_PIPE = 141     # 128 + SIGPIPE, as a program killed by it (`sphfsi check CASE | head`)
TERMINATED = 143      # 128 + SIGTERM
