"""Talking to a Turbo PMAC2: wire codec, transports, typed commands and the guard, programs."""
