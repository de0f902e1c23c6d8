# Multi-objective H-infinity state-feedback gain, Zhang et al. 2019, Eqs. 11-12 and 21-23.
# Written by panto_controller.design.write_gain_yaml; closed_loop_poles are [real, imag] in rad/s.
pantograph: dsa380
state: [x1, x1_dot, x2, x2_dot, x3, x3_dot]
convention: u = K (x_hat - x_op); u > 0 is an upward force on the last mass, N; x
  in m and m/s
K: [-5307.13507933946, 206.4668334466313, 14446.819063110945, -5.330690671423326,
  -10425.733287357632, -284.74628066992466]
gamma: 0.2829042361464632
u_max_N: 100.0
dx_max_m: 0.01
rho_N2s: 300.0
catenary_stiffness_N_per_m: 4274.502176872906
closed_loop_poles:
- [-9.813678982133478, 80.85054022177776]
- [-9.813678982133478, -80.85054022177776]
- [-14.606124945620007, 42.09845893726932]
- [-14.606124945620007, -42.09845893726932]
- [-6.161771992067576, 15.591894977645604]
- [-6.161771992067576, -15.591894977645604]
solver: CLARABEL
status: optimal
meta: {line: beijing_tianjin, speed_kmh: 280.0, written_utc: '2026-12-13T09:16:22Z'}
