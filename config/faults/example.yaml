# Faults of one run (panto simulate --faults config/faults/example.yaml); keys: panto_msgs_py/fault_spec.py.
# Channels are the pantograph masses: 0 = collector, 1 = upper frame, 2 = lower frame.
sensors:
  - {kind: dropout, channel: 0, probability: 0.01, burst_steps: 5}
  - {kind: outliers, channel: 1, rate: 0.005, magnitude_m: 0.05}
  - {kind: bias, channel: 2, step_m: 0.002, drift_m_per_s: 0.0005, start_s: 1.0}
actuator:
  - {kind: rate_limit, rate_N_per_s: 5000.0}
  - {kind: saturation, limit_N: 60.0}
links:
  - {topic: controller/actuator_force, drop_rate: 0.02, delay_steps: 0}
