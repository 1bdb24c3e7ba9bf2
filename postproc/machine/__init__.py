"""The machine: a bed's model, file in and validated, and what follows from its geometry —
kinematics, the pose of the plate for a machine position, rotations — for every later stage.

``load``, ``presets``, ``from_toml``, ``from_dict`` and :class:`Machine` are the
model's public names (:mod:`postproc.machine.model`); the rest live in their
modules: ``kinematics`` (inverse, forward, Jacobians), ``posemap`` (machine
position to plate pose), ``rotation``, and ``kernels`` (the conventions as
compiled structure-of-arrays kernels).
"""

from .model import Machine, MachineSpec, from_dict, from_toml, load, presets

__all__ = ["Machine", "MachineSpec", "from_dict", "from_toml", "load", "presets"]
