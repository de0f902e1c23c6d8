# DSA380 pantograph, nominal parameters: Zhang et al. 2019, Table 1 ("Nominal Value").
# A chain of lumped masses, mass 1 = collector (in contact with the wire), last mass = lower frame.
# stiffnesses[i] / dampings[i] join mass i to mass i+1; the last entry joins the last mass to the car roof (Eq. 1).
name: dsa380
description: "DSA380, Table 1 nominal"
masses_kg: [7.12, 6.0, 5.8]
stiffnesses_N_per_m: [9430.0, 14100.0, 0.1]
dampings_Ns_per_m: [0.0, 0.0, 70.0]
uplift:
  # Static uplift law F_l(v) = static_N + aero_coefficient * v^2 (v in km/h), acting on the last mass (Eq. 1).
  # The paper does not state F_l. Default: the EN 50367:2012 (Table 6) target mean contact force for
  # AC lines above 200 km/h, Fm = 0.00047 v^2 + 90 N, since the mean contact force equals the net lift.
  static_N: 90.0
  aero_coefficient_N_per_kmh2: 0.00047
