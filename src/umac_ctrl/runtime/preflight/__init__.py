"""`umac-ctrl preflight`: will this PC and this link hold the loop's rate?

Read-only by construction: the link part sends only typed reads (identity, I10, the reads of
the cycle line); nothing moves, enables or changes the controller. Parts, one module each:

- :mod:`.wakeups`: the loop's own scheduler at the configured rate, as cyclictest does;
- :mod:`.obstacles`: what stands in the way of real time on this PC, one line each;
- :mod:`.compute`: one control cycle's computation (codec + supervisor + controller step);
- :mod:`.link`: the read-only part of the cycle line over the configured transport;
- :mod:`.verdict`: the highest rate at which round trip + computation fit the period;
- :mod:`.store`: the last verdict per config and link, for the warning of run and dry-run.
"""
