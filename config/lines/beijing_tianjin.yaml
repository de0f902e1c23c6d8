# Beijing-Tianjin high-speed line catenary: Zhang et al. 2019, Table 2, plus documented choices for
# what Table 2 does not give (marked "choice"). Units SI unless the key says otherwise.
name: beijing_tianjin
description: "Beijing-Tianjin simple chain catenary (Zhang et al. 2019, Table 2)"
span_m: 48.0                         # Table 2
encumbrance_m: 1.6                   # Table 2: messenger above contact wire at the supports
stagger_m: 0.2                       # Table 2 (+/-200 mm); lateral, not used by the vertical-plane model
contact_wire:
  tension_N: 27000.0                 # Table 2
  mass_per_m_kg: 1.083               # Table 2
  EI_Nm2: 195.0                      # choice: EN 50318 reference contact-wire bending stiffness
  # Table 2 prints "Pre-sag 5 per mille". Read literally (5/1000 of the 48 m span) it is 0.24 m at
  # mid-span, ten times any high-speed design value: with it the DSA380 at 280 km/h has a contact
  # force sigma several times the uncontrolled one the paper reports. We read it as 5 per ten
  # thousand (0.5 per mille = 24 mm), the usual 1/2000-of-span pre-sag of 350 km/h lines; the
  # comparison of readings is printed by `panto simulate --presag-per-mille X` runs in the README.
  presag_per_mille: 0.5
messenger_wire:
  tension_N: 21000.0                 # Table 2
  mass_per_m_kg: 1.068               # Table 2
  EI_Nm2: 131.7                      # choice: EN 50318 reference messenger-wire bending stiffness
droppers:
  # Table 2: five droppers, intervals 5 m / 9.5 m / 9.5 m / 9.5 m / 9.5 m / 5 m within the 48 m span.
  positions_m: [5.0, 14.5, 24.0, 33.5, 43.0]
  stiffness_N_per_m: 100000.0        # choice: EN 50318 reference dropper (tension only; slack in compression)
  contact_clamp_mass_kg: 0.195       # choice: dropper clamp + half the dropper on the contact wire
  messenger_clamp_mass_kg: 0.165     # choice: dropper clamp + half the dropper on the messenger
steady_arm:
  # A hinged registration arm resists vertical motion only through the radial pull P it carries:
  # k = P / l. With stagger s = 0.2 m alternating over span L, P = T * 2 * (2 s / L) = 450 N; with an
  # arm length l = 1.0 m (choice) k = 450 N/m. A rigid support would make a hard spot at every mast.
  stiffness_N_per_m: 450.0
  mass_kg: 1.0                       # choice: registration arm mass lumped at the contact wire
messenger_support:
  stiffness_N_per_m: 50000.0         # choice: EN 50318 reference messenger support
damping:
  # Rayleigh damping fitted to this modal damping ratio at the two frequencies (choice: EN 50318 reference).
  ratio: 0.005
  f1_Hz: 1.0
  f2_Hz: 20.0
contact_stiffness_N_per_m: 50000.0   # penalty contact stiffness (EN 50318 common choice)
