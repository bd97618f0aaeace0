# Parameters of the allegro_can_driver node (lab PC defaults; see README.md for each one).
allegro_can_driver:
  ros__parameters:
    interface: socketcan
    channel: can0
    bitrate: 1000000
    device_id: 0
    torque_scale: 1200.0        # PWM counts per N·m (uncalibrated)
    max_torque: 0.65            # N·m per joint; per-joint PWM clamps always hold as well
    command_timeout: 0.05       # s
    position_timeout: 0.1       # s
    reconnect_period: 0.5       # s
    startup_timeout: 0.5        # s
    second_sender_listen: 0.05  # s
    position_period_ms: 3
    temperature_period_ms: 1000
    status_period_ms: 0
    periodic_read_length: 6
    info_period: 1.0            # s
    velocity_cutoff_hz: 60.0
    diagnostics_period: 1.0     # s
    emulate_hand: false
    autostart: false
