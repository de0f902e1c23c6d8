# Zhang et al. 2019, Section IV, as a campaign: `panto campaign config/campaigns/paper.yaml`.
# `panto experiment paper` runs these cases (its --spans / --seeds replace base.spans and the seeds)
# and builds its side-by-side table from their results. 36 cases, 8 passive twins.
name: paper
base: {line: beijing_tianjin, pantograph: dsa380, spans: 12, control: true}
# Figs. 8-11: the gain designed on the nominal model, three sensor-noise seeds per speed.
grid: {speed_kmh: [280.0, 320.0, 360.0], seed: [0, 1, 2]}
cases:
  # Beyond the paper: its printed gain of Sec. IV-B, K = 1e3 [-3.3868, 0.0736, 4.7303, 0.0016, -3.2227, -0.1139],
  # written as the float64 values of 1e3 * [...] (panto_controller.hinf_lmi.paper_gain; the test checks them).
  - {speed_kmh: 280.0, seed: 0, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 280.0, seed: 1, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 280.0, seed: 2, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 320.0, seed: 0, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 320.0, seed: 1, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 320.0, seed: 2, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 360.0, seed: 0, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 360.0, seed: 1, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  - {speed_kmh: 360.0, seed: 2, gain_K: [-3386.8, 73.6, 4730.299999999999, 1.6, -3222.7000000000003, -113.9]}
  # Fig. 13: thresholded actuation (Eq. 25), thresholds derived from the unprocessed run of the same seed.
  - {speed_kmh: 280.0, seed: 0, threshold: true}
  - {speed_kmh: 280.0, seed: 1, threshold: true}
  - {speed_kmh: 280.0, seed: 2, threshold: true}
  # Table 1 variants under the nominal estimator and gain (model_pantograph: what they believe in).
  - {speed_kmh: 280.0, seed: 0, pantograph: dsa380_case1, model_pantograph: dsa380}
  - {speed_kmh: 280.0, seed: 1, pantograph: dsa380_case1, model_pantograph: dsa380}
  - {speed_kmh: 280.0, seed: 2, pantograph: dsa380_case1, model_pantograph: dsa380}
  - {speed_kmh: 280.0, seed: 0, pantograph: dsa380_case2, model_pantograph: dsa380}
  - {speed_kmh: 280.0, seed: 1, pantograph: dsa380_case2, model_pantograph: dsa380}
  - {speed_kmh: 280.0, seed: 2, pantograph: dsa380_case2, model_pantograph: dsa380}
  # Fig. 15, Eq. (26): the paper gives no A or lambda; lambda = 10 m (7.8 Hz at 280 km/h), A = 2, 5, 10 mm.
  - {speed_kmh: 280.0, seed: 0, unevenness: [0.002, 10.0]}
  - {speed_kmh: 280.0, seed: 1, unevenness: [0.002, 10.0]}
  - {speed_kmh: 280.0, seed: 2, unevenness: [0.002, 10.0]}
  - {speed_kmh: 280.0, seed: 0, unevenness: [0.005, 10.0]}
  - {speed_kmh: 280.0, seed: 1, unevenness: [0.005, 10.0]}
  - {speed_kmh: 280.0, seed: 2, unevenness: [0.005, 10.0]}
  - {speed_kmh: 280.0, seed: 0, unevenness: [0.01, 10.0]}
  - {speed_kmh: 280.0, seed: 1, unevenness: [0.01, 10.0]}
  - {speed_kmh: 280.0, seed: 2, unevenness: [0.01, 10.0]}
