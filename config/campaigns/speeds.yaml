# The issue's example: three speeds x three sensor-noise seeds on 12 spans, controlled.
name: speeds
base: {line: beijing_tianjin, spans: 12, control: true}
grid: {speed_kmh: [280.0, 320.0, 360.0], seed: [0, 1, 2]}
cases: []
