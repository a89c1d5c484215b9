# A fault starting or ending in a simulated run (topic faults, under the robot's namespace),
# sent by the plant node at the tick it takes effect (flapping_sil/engine/faults.py has the
# kinds and what they do). Transient local: a recorder that joins late gets the timeline.

std_msgs/Header header   # sim time of the tick it takes effect
string name              # the scenario's name for the fault
string kind              # wind, thrust_loss, actuator_slow, actuator_stuck, com_shift, imu_bias, imu_dropout, mocap_dropout, mocap_latency
bool active              # true: it starts now; false: it ends now
float64 start_s          # its window [s of sim time]
float64 end_s            # inf: to the end of the run
string settings          # the kind's settings as JSON, e.g. {"fraction": 0.2, "propulsor": "left"}
