"""hexapod-post core: machine model, kinematics and the post-processing pipeline.

Conventions, stated once for the whole package (see docs/kinematics.md):
millimetres and degrees at every public interface, radians only inside; a pose
is ``x, y, z, roll, pitch, yaw`` (the top-plate frame's origin in the base frame
and R = Rz(yaw)·Ry(pitch)·Rx(roll)); a leg length is the joint-to-joint distance
and an extension is length minus the machine's retracted length.

The folders are the stages of the main job, each below the ones that use it:
``runtime`` (compiled kernels, processes, rings) and ``canon.py`` (the canonical
moves, the seam) at the ground; ``machine`` (the model and its kinematics) and
``gcode`` (the language); ``motion`` (fixture, path, timing); ``checks``;
``output`` and ``canbus`` (the sinks); ``pipeline.py`` (the job), ``placement.py``
(a search that runs it); ``cli`` on top.
"""

__version__ = "0.1.0"
