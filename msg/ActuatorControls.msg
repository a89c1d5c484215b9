# Robot-neutral actuator command (after PX4's ActuatorMotors/ActuatorServos): one vector of
# actuator inputs in the order and units the robot's plant defines, and their names. Used
# by robots whose commands are not the Nimble's dihedral and two flapping frequencies,
# e.g. the four-bar robot's six wingbeat segment durations (docs/messages.md).

# stamp = time (sim time in lockstep) of the plant state this command answers;
# frame_id = "base_link".
std_msgs/Header header

# Index of the plant event this command answers: for a once-per-wingbeat controller, the
# wingbeat (the k-th section state), for a per-tick controller the control tick.
uint64 tick

# The actuator inputs, in the order of `names` (the plant's input names), SI units.
float64[] controls
string[] names
