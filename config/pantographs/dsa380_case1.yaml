# DSA380, Zhang et al. 2019, Table 1, perturbation case 1 (mass/stiffness/damping changed by about 10 %).
name: dsa380_case1
description: "DSA380, Table 1 perturbation case 1"
masses_kg: [7.832, 5.4, 6.38]
stiffnesses_N_per_m: [10373.0, 12690.0, 0.09]
dampings_Ns_per_m: [0.0, 0.0, 63.0]
uplift:
  static_N: 90.0
  aero_coefficient_N_per_kmh2: 0.00047
