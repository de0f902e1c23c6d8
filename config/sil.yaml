# Node parameters of the SIL graph (scripts/run_sil.sh; each node: --ros-args --params-file config/sil.yaml).
# The /** block is the scenario, shared by every node under the run_sil.sh flag names, so a later
# `-p speed:=320.0` or a second params file's /** block overrides it for all of them at once.
# Floats are written as floats (7.0, not 7): ROS parameter types are strict.
/**:
  ros__parameters:
    use_sim_time: true
    line: beijing_tianjin
    speed: 280.0
    spans: 12
    pantograph: dsa380
    dt: 0.001
    element_length: 0.5
    unevenness_amplitude: 0.0
    unevenness_wavelength: 0.0
    control_period_steps: 1
    seed: 0
    control: true
    threshold: false
    # k_bar of Beijing-Tianjin (N/m): config/stiffness/beijing_tianjin.yaml; run_sil.sh sets it for --line
    catenary_stiffness: 4274.013968362923
    # the recorder takes the loop from each node's batched <node>/record_feed (panto_msgs_py.record_feed):
    # the same recording, far fewer messages per step; false = one subscription per topic
    record_feed: true
plant:
  ros__parameters:
    mode: lockstep
    real_time_factor: 1.0
    distance_m: 0.0
    duration_s: 0.0
    actuator_timeout_s: 5.0
    give_up_after_s: 30.0
    stop_on_timeout: false
    actuator_model: none
    actuator_delay_steps: 0
    actuator_time_constant: 0.01
    wait_for_graph: true
    wait_for_recorder: false
    graph_timeout_s: 60.0
    startup_settle_s: 1.5
    allow_supercritical: false
    mesh: full
    window_spans: 30
    kernel: blas
    analysis_spans: 2
sensors:
  ros__parameters:
    sensor_noise_std: 0.01
estimator:
  ros__parameters:
    filter_alpha: 1.01
    filter_process_variance: 1.0e-08
    filter_measurement_variance: 0.0001
    filter_initial_variance: 1.0e-06
    filter_disturbance_variance: 100.0
    force_timeout_s: 1.0
controller:
  ros__parameters:
    controller: hinf
    gain_file: ''
    u_max: 100.0
    dx_max: 0.01
    rho: 300.0
    washout_cutoff: 0.3
    force_washout_cutoff: 0.1
    threshold_decision_cutoff: 4.0
    threshold_u_s: 0.0
    threshold_u_h: 20.0
    threshold_u_l: -20.0
    stale_after_periods: 5
