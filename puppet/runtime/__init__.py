"""The performance runtime: a fixed-rate loop that streams a reference to the servos safely.

One job per module:

- `schedule`: absolute-deadline fixed-rate scheduler (overruns counted, catch-up without bursts).
- `ramp`: minimum-jerk ramps at a capped joint speed (start, stop, between loops).
- `take`: take files (JSON-in-comments header + CSV rows), writer flushed per frame, reader.
- `sources`: reference sources (live simulation through IK, takes, particle trajectories).
- `stats`: per-cycle accounting and the ``--stats`` JSON.
- `status`: the live terminal status line and the end summary.
- `performance`: the orchestration (connect, verify, ramp in, stream, ramp out, torque policy).
"""
