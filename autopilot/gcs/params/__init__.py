"""MAVLink parameters of the autopilot: the controller gains, the controller choice and the
flight settings as PX4-style parameters, served over the parameter protocol and kept in
QGroundControl / MAVProxy parameter files.

* :mod:`.encoding`: values on the wire (PX4's bytewise INT32 encoding, float32 decimals,
  param_id);
* :mod:`.definitions`: one definition per parameter name, in wire order, generated from the
  dataclass declarations (:mod:`autopilot.parameters`);
* :mod:`.table`: the table of current values that reads, writes and validates them;
* :mod:`.protocol`: PARAM_REQUEST_LIST / _READ and PARAM_SET answered with PARAM_VALUE;
* :mod:`.files`: QGroundControl and MAVProxy parameter files.
"""
