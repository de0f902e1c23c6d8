# Multi-objective H-infinity state-feedback gain, Zhang et al. 2019, Eqs. 11-12 and 21-23.
# Written by panto_controller.design.write_gain_yaml; closed_loop_poles are [real, imag] in rad/s.
pantograph: dsa380
state: [x1, x1_dot, x2, x2_dot, x3, x3_dot]
convention: u = K (x_hat - x_op); u > 0 is an upward force on the last mass, N; x
  in m and m/s
K: [-5051.9178699490085, 194.67805943176256, 10412.711655817788, 70.87564930722462,
  -5739.29366598069, -197.34792178432252]
gamma: 0.2677313467673278
u_max_N: 100.0
dx_max_m: 0.02
rho_N2s: 300.0
catenary_stiffness_N_per_m: 4274.502176612311
closed_loop_poles:
- [-8.478443099759168, 79.9107669225741]
- [-8.478443099759168, -79.9107669225741]
- [-12.344524877572761, 43.33807766513523]
- [-12.344524877572761, -43.33807766513523]
- [-2.2242666592475713, 13.03803560386121]
- [-2.2242666592475713, -13.03803560386121]
solver: CLARABEL
status: optimal
meta: {line: beijing_tianjin, speed_kmh: 280.0, written_utc: '2026-12-13T09:11:07Z'}
