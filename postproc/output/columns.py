"""The columns of the streams every output writes, named once (light: no numpy)."""

POSE_COLUMNS = ("x", "y", "z", "roll", "pitch", "yaw")
"""A pose's columns: mm and deg, R = Rz(yaw)·Ry(pitch)·Rx(roll) (docs/kinematics.md)."""
LEG_COLUMNS = tuple(f"l{i}" for i in range(1, 7))
"""Leg lengths joint to joint, mm, legs 1..6."""
