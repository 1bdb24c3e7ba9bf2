"""hexapod-post hardware-in-the-loop simulation: the legs' actuators (work in progress)."""
