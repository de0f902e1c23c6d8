# DSA380, Zhang et al. 2019, Table 1, perturbation case 2 (mass/stiffness/damping changed by about 20 %).
name: dsa380_case2
description: "DSA380, Table 1 perturbation case 2"
masses_kg: [8.544, 4.8, 6.96]
stiffnesses_N_per_m: [11316.0, 11280.0, 0.08]
dampings_Ns_per_m: [0.0, 0.0, 56.0]
uplift:
  static_N: 90.0
  aero_coefficient_N_per_kmh2: 0.00047
