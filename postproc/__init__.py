"""hexapod-post core: machine model, kinematics and the post-processing pipeline.

Conventions, stated once for the whole package (see docs/kinematics.md):
millimetres and degrees at every public interface, radians only inside; a pose
is ``x, y, z, roll, pitch, yaw`` (the top-plate frame's origin in the base frame
and R = Rz(yaw)·Ry(pitch)·Rx(roll)); a leg length is the joint-to-joint distance
and an extension is length minus the machine's retracted length.
"""

__version__ = "0.1.0"
