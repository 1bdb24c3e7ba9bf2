"""``postproc.kinematics``: the public name of the batched kinematics, which live in
:mod:`postproc.machine.kinematics`; importing this module gives that one itself."""

import sys

from .machine import kinematics

sys.modules[__name__] = kinematics
