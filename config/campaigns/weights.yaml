# A Pareto study: sigma(F) reduction against control-force RMS over the design weights (Eqs. 8, 22-23).
name: weights
base: {line: beijing_tianjin, spans: 12, control: true, speed_kmh: 280.0}
grid: {controller_settings.u_max: [50.0, 100.0, 200.0], controller_settings.rho: [100.0, 300.0], seed: [0, 1]}
