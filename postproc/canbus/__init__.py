"""CANopen CiA 402 output: leg setpoints as cyclic synchronous position frames to six drives.

``protocol`` holds the wire format (COB-IDs, controlword and statusword, the
position unit), ``bus`` opens python-can buses the python-can way, and
``master`` brings the drives up and streams a job to them.
"""
