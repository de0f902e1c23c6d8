# EN 50318:2002 Annex A reference pantograph, two lumped masses (values: shared/data/en50318_2002_reference.yaml,
# "secondary"). Mass 1 = head, mass 2 = frame; k1/c1 join head and frame, k2/c2 join frame and roof.
name: en50318_2002
description: "EN 50318:2002 reference pantograph (two-mass)"
masses_kg: [7.2, 15.0]
stiffnesses_N_per_m: [4200.0, 50.0]
dampings_Ns_per_m: [10.0, 90.0]
uplift:
  # The data file asks for a constant static force giving the standard's mean contact force. We use
  # 120 N, the static force of the reference model as reproduced publicly; the mean contact force then
  # comes out slightly below it because the frame's 50 N/m spring is referenced at the static height.
  static_N: 120.0
  aero_coefficient_N_per_kmh2: 0.0
