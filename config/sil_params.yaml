# ROS parameters of the SIL nodes (ros__parameters format). The scenario and run are
# given on the command line / launch arguments. Everything here can be set at start-up
# with -p; while running (`ros2 param set`) only those marked "live" change anything —
# the others are read-only and a set is refused, never accepted and ignored.
# Keys are /**/NODE so they reach a node in any namespace (a namespaced run, each robot of
# a multi-robot simulation); a plain NODE key matches the root namespace only.
/**:
  ros__parameters:
    # lockstep | realtime (read-only). The whole graph's: every node's QoS depends on it, and in
    # lockstep every node but the plant (which owns /clock) and the logger runs on sim time.
    mode: lockstep
/**/plant:
  ros__parameters:
    watchdog_timeout_s: 2.0     # silence of the controller before the watchdog acts (live)
    startup_timeout_s: 120.0    # first command (node start-up, numba compilation) (read-only)
    watchdog_action: stop       # stop (exit code 3) | hold (keep the last command) (read-only)
    controller_node: ""         # the node whose commands fly; "": the one publishing them at start (read-only)
    bad_command_error_fraction: 0.1   # share of bad commands in a 1 s report that makes it an ERROR (read-only)
    command_delay_ticks: -1     # -1: the scenario's engine.command_delay_ticks; 1: pipelined, one tick late (read-only)
    tf_rate_hz: 128             # odom -> base_link on /tf: the tick rate over a whole number, 0 = none (read-only)
    timing_violations_allowed: 0   # real time: ticks that may fly a late command before exit code 5 (read-only)
    # wait_for_nodes: [logger]  # first messages wait for these (run --bag / bag:= set it for all four nodes)
    # arbitrated: false         # true: one robot of a multi-robot simulation (run --robot / multi_robot.launch.py set it) (read-only)
/**/autopilot:
  ros__parameters:
    command_delay_ticks: -1
    pd.kp: 0.511                # live, as every autopilot gain (pd.*, reference.*, command_filter.*)
    pd.kd: 0.0654               # live on the autopilot; scheduled_pd refuses it (schedule.kd is live there)
/**/clock:                      # the clock node of a multi-robot simulation
  ros__parameters:
    startup_timeout_s: 120.0    # every robot's first tick and first step (read-only)
    watchdog_timeout_s: 5.0     # the clock standing still this long ends the simulation; above the plants' (live)
