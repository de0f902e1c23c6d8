# Static catenary stiffness of line beijing_tianjin: Zhang et al. 2019, Eq. 9, fitted against the position
# s within a span (periodic: each Gaussian is summed over its images s - b + j*span_m).
# k(s) = sum_i a_i exp(-((s - b_i)/c_i)^2); written by panto_controller.stiffness_fit.
line: beijing_tianjin
span_m: 48.0
terms:
- {a_N_per_m: 893.558252680893, b_m: 4.938648901109063, c_m: 1.1049661485095361}
- {a_N_per_m: 5416.534146172204, b_m: 43.84053899332011, c_m: 6.7626764301825215}
- {a_N_per_m: 209.2443471818685, b_m: 14.470813505718526, c_m: 0.8959708244748713}
- {a_N_per_m: 3580.610489071101, b_m: 13.416684821452016, c_m: 7.254275248685788}
- {a_N_per_m: 2931.3138589550013, b_m: 24.815144760707266, c_m: 6.119888622836166}
- {a_N_per_m: 2919.3008284505904, b_m: 33.668304628692184, c_m: 5.015697718138438}
- {a_N_per_m: 3791.143849608329, b_m: 4.520116296702717, c_m: 4.836836066088114}
- {a_N_per_m: 930.311894976333, b_m: 43.06979473631663, c_m: 1.1398162627954198}
mean_stiffness_N_per_m: 4274.530983857032
rms_error_N_per_m: 33.47970096827758
max_relative_error: 0.03085912029550121
meta: {spans: 5, points: 97, source: panto design stiffness (FE point-load stiffness
    of the central span), written_utc: '2026-12-13T09:11:06Z'}
