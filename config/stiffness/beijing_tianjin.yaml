# Static catenary stiffness of line beijing_tianjin: Zhang et al. 2019, Eq. 9, fitted against the position
# s within a span (periodic: each Gaussian is summed over its images s - b + j*span_m).
# k(s) = sum_i a_i exp(-((s - b_i)/c_i)^2); written by panto_controller.stiffness_fit.
line: beijing_tianjin
span_m: 48.0
terms:
- {a_N_per_m: 889.3166292603909, b_m: 4.93568346695123, c_m: 1.1299146356907797}
- {a_N_per_m: 3794.0235092636854, b_m: 4.5354896671184886, c_m: 4.8627176629757605}
- {a_N_per_m: 209.3377071499609, b_m: 14.469680641208816, c_m: 0.897361651450658}
- {a_N_per_m: 3569.596494779342, b_m: 13.432631941917357, c_m: 7.194587205447638}
- {a_N_per_m: 2945.2772636411974, b_m: 24.806466165840863, c_m: 6.147728788479265}
- {a_N_per_m: 2898.2493911273646, b_m: 33.66087823964655, c_m: 4.99794283084343}
- {a_N_per_m: 5407.343375514054, b_m: 43.83299486542348, c_m: 6.797205389503292}
- {a_N_per_m: 924.7104664485273, b_m: 43.073001392240336, c_m: 1.1618595534368876}
mean_stiffness_N_per_m: 4274.013968362923
rms_error_N_per_m: 32.45557422101328
max_relative_error: 0.03086406025221337
meta: {spans: 12, points: 97, element_length_m: 0.5, line_digest: 4379bfa432c461310f5842c5de3f4057c983985e61a056233ed022c61c24fb40,
  source: panto design stiffness (FE point-load stiffness of the central span), written_utc: '2026-12-15T14:58:28Z'}
