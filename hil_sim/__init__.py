"""Software-in-the-loop stand-in for the UMAC: plant, drives, encoders and a PMAC emulator."""
