# EN 50318:2002 Annex A reference catenary, from shared/data/en50318_2002_reference.yaml ("secondary"
# values, reproduced in public code). Values not in that file are marked "choice".
name: en50318_2002
description: "EN 50318:2002 reference catenary"
span_m: 60.0
encumbrance_m: 1.2                   # choice: system height of the reference model as commonly reproduced
stagger_m: 0.0                       # not used by the vertical-plane model
contact_wire:
  tension_N: 20000.0
  mass_per_m_kg: 1.35
  EI_Nm2: 195.0
  presag_per_mille: 0.0              # choice: the reference model as reproduced has no contact-wire pre-sag
messenger_wire:
  tension_N: 16000.0
  mass_per_m_kg: 1.07
  EI_Nm2: 131.7
droppers:
  positions_m: [5.0, 10.5, 17.0, 23.5, 30.0, 36.5, 43.0, 49.5, 55.0]
  stiffness_N_per_m: 100000.0
  contact_clamp_mass_kg: 0.195       # choice
  messenger_clamp_mass_kg: 0.165     # choice
steady_arm:
  stiffness_N_per_m: 300.0           # data file: hinged steady arm (radial pull / arm length)
  mass_kg: 1.0                       # choice
messenger_support:
  stiffness_N_per_m: 50000.0
damping:
  ratio: 0.005                       # data file: 0.5 % modal, Rayleigh fitted at 1 Hz and 20 Hz
  f1_Hz: 1.0
  f2_Hz: 20.0
contact_stiffness_N_per_m: 50000.0
