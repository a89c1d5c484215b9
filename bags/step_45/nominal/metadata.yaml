rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 4992187500
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 2560
  topics_with_message_count:
  - topic_metadata:
      name: /ground_truth
      type: nav_msgs/msg/Odometry
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 512
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
    message_count: 640
  - topic_metadata:
      name: /pilot/setpoint
      type: flapping_sil/msg/PilotSetpoint
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 512
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_c23e6206960fcb23061cd5327d5aebc3d18128dd7c5ba422cd4335d6fbd3067d
    message_count: 640
  - topic_metadata:
      name: /autopilot/status
      type: flapping_sil/msg/AutopilotStatus
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 512
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_73e3b36f079221451b200a743b61cbcdf039827c175d42e12c34a079d1c8a13b
    message_count: 640
  - topic_metadata:
      name: /actuator_state
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 512
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 640
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - nominal_0.mcap
  files:
  - path: nominal_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 4992187500
    message_count: 2560
  custom_data:
    scenario: step_45
    variant: nominal
    repeat: '0'
    setpoint_delay_s: '0.010916930683720558'
    seed: '8342848399456662086'
    attitude_source: mocap
    plant: delfly_nimble
    plant_parameters: '{"cop_above_com": 0.0271, "cop_forward_of_com": 0.0, "dihedral_correction":
      0.094, "dihedral_limit_deg": 18.0, "dihedral_omega_n": 40.0, "dihedral_zeta":
      0.634, "drag_bx": 0.00421, "drag_bz": 0.000916, "drag_model": "linear", "flap_amplitude_deg":
      40.0, "flapping_tau": 0.0796, "freq_max_hz": 22.0, "freq_min_hz": 0.0, "gravity":
      9.81, "hinge_to_cop": 0.081, "inertia_yy": 0.000126, "mass": 0.0294, "thrust_c1":
      0.0114, "thrust_c2": -0.0449, "wing_length": 0.14}'
    autopilot_parameters: '{"attitude_source": "mocap", "command_filter": {"cutoff_hz":
      15.0, "enabled": true, "sample_rate_hz": 512.0, "variant": "integer"}, "control_rate_hz":
      512.0, "estimator": {"gravity_heuristic_factor": 0, "low_pass_rates": true,
      "omega": 0.063, "propagate_dt_mode": "nominal_500hz", "zeta": 0.9}, "pd": {"cmd_max":
      0.3141592653589793, "integral_max": 1.9073486328125, "kd": 0.0654, "kff": 0.0,
      "ki": 0.0, "kp": 0.511}, "reference": {"max_q": 6.981317007977318, "max_qdot":
      139.62634015954637, "omega": 13.962634015954636, "rate_clipping": false, "zeta":
      0.85}}'
    graph_run: '0'
    scenario_file: config/scenarios/step_45.yaml
    reference_rate_hz: '128.0'
  ros_distro: kilted
