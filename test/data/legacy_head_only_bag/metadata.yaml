rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    controller_model: '{"mass_scale": 1.0, "payload_kg": 0.0, "force_limit_n": 10000.0}'
    disturbance: '{"type": "uniform_random", "min_n": 0.0, "max_n": 1000.0, "direction":
      [1.0, 0.0, 0.0], "hold_s": 0.1, "seed": 1}'
    duration_s: '0.6'
    engraver_ros.version: 0.1.0
    gains: '{"pd": {"kp": [2000.0, 2000.0, 2000.0], "kd": [6000.0, 6000.0, 6000.0]},
      "pd_gravity": {"kp": [2000.0, 2000.0, 2000.0], "kd": [6000.0, 6000.0, 6000.0]},
      "computed_torque": {"kp": [2000.0, 2000.0, 2000.0], "kd": [89.44, 89.44, 89.44]}}'
    law: computed_torque
    machine: '{"r1_m": 0.378, "r2_m": 0.25, "tool_length_m": 0.15, "platform_mass_kg":
      35.0, "platform_com_offset_m": 0.05, "platform_inertia_kg_m2": [0.6, 0.6, 1.1],
      "cylinder_mass_kg": 15.0, "cylinder_com_m": 0.12, "cylinder_inertia_kg_m2":
      0.12, "piston_mass_kg": 10.0, "piston_com_m": 0.12, "piston_inertia_kg_m2":
      0.08, "chain_mass_kg": 0.0, "chain_com_m": 0.15, "chain_inertia_kg_m2": [0.05,
      0.05, 0.005], "payload_mass_kg": 0.0, "gravity_m_s2": 9.80665, "rod_length_min_m":
      0.25, "rod_length_max_m": 0.6, "zp_min_m": 0.2, "zp_max_m": 0.55, "tilt_max_rad":
      0.5236, "rod_force_max_n": 10000.0, "external_force_max_n": 5000.0, "end_stop_stiffness_n_m":
      2000000.0, "end_stop_damping_n_s_m": 20000.0, "home_zp_m": 0.35, "path_velocity_max_m_s":
      0.25, "path_acceleration_max_m_s2": 2.0, "path_jerk_max_m_s3": 50.0, "path_tolerance_m":
      5e-05, "rod_velocity_max_m_s": 0.2, "rod_acceleration_max_m_s2": 2.0, "tool_length_offsets_m":
      [0.0, 0.01, 0.025], "gantry_x_mass_kg": 40.0, "gantry_y_mass_kg": 90.0, "gantry_x_lead_m":
      0.01, "gantry_x_motor_inertia_kg_m2": 5e-05, "gantry_y_pinion_radius_m": 0.025,
      "gantry_y_motor_inertia_kg_m2": 0.01, "gantry_x_viscous_n_s_m": 60.0, "gantry_y_viscous_n_s_m":
      100.0, "gantry_x_coulomb_n": 15.0, "gantry_y_coulomb_n": 30.0, "gantry_coulomb_velocity_m_s":
      0.001, "gantry_x_force_max_n": 3000.0, "gantry_y_force_max_n": 4000.0, "gantry_x_velocity_max_m_s":
      0.5, "gantry_y_velocity_max_m_s": 0.5, "gantry_x_acceleration_max_m_s2": 3.0,
      "gantry_y_acceleration_max_m_s2": 3.0, "gantry_x_min_m": -0.25, "gantry_x_max_m":
      0.25, "gantry_y_min_m": -0.2, "gantry_y_max_m": 0.2}'
    mode: lockstep
    params_files: 
      /tmp/old/config/machine.yaml,/work/main/test/data/legacy_head_only.yaml,/tmp/old/config/computed_torque.yaml,/tmp/engraver_run_53x2h9pl.yaml
    rate_hz: '1000.0'
    ros_domain_id: '201'
    scenario: legacy_head_only
    seed: '1'
    started_utc: '2026-12-16T08:02:00.687407Z'
  duration:
    nanoseconds: 599000000
  files:
  - duration:
      nanoseconds: 599000000
    message_count: 3001
    path: legacy_head_only_bag.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 3001
  relative_file_paths:
  - legacy_head_only_bag.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 601
    topic_metadata:
      name: /tip/reference
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: trajectory_msgs/msg/MultiDOFJointTrajectory
      type_description_hash: 
        RIHS01_3a18fd095292a65cfde8833c72985a30af981f3ec44494655c6267262b443a4a
  - message_count: 600
    topic_metadata:
      name: /joint_states
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 600
    topic_metadata:
      name: /tip/state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 600
    topic_metadata:
      name: /disturbance/applied
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  - message_count: 600
    topic_metadata:
      name: /rod_forces/command
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  version: 9
