# What the seed paper publishes, for the "paper" columns of `wmr-drive paper`'s report.
# Paper: "A Position Control Differential Drive Wheeled Mobile Robot" (Tables II-VII and the
# figures quoted in the text of Section V). Every number is copied as printed, in the paper's
# own units; the paper gives no error bars and no thresholds. Strings are the paper's words.
#
# Controllers: A = conventional, B = position-orientation, C = proposed.
# Scenario: the diagonal (0, 0) -> (10, 10), plotted every 10 ms, with the gains of Table VI.
# Wheel 1 is the right wheel and wheel 2 the left one (docs/controllers.md, "Choosing a controller": Table I's labels
# contradict the paper's own kinematic equations, which hold as printed with this choice).
#
# Loaded by wmr_drive.tools.paper.published; `wmr-drive paper --published FILE` reads another
# file laid out the same way.

table_2_position:  # Table II, position trajectory (x and y rows)
  x:
    time_s: {A: 2.87, B: 0.77, C: 0.001}
    rate: {A: "continuous vibration", B: "good", C: "very good"}
  y:
    time_s: {A: 2.75, B: 0.64, C: 0.012}
    rate: {A: "continuous vibration", B: "good", C: "very good"}

table_3_orientation:  # Table III, orientation trajectory
  limit_rad: {A: "continuously decrease", B: "1.34~0.23", C: 0.750}
  convergence_time_s: {A: "no convergence", B: 0.877, C: 0.002}

table_4_body_velocity:  # Table IV, body velocity ("velocity in Y")
  max_m_s: {A: 1.641, B: 0.232, C: 0.103}
  min_m_s: {A: -1.695, B: 0.068, C: 0.092}

table_5_wheel_speeds:  # Table V, mean wheel speeds of controller C
  equal_radii:  # the paper's "simulation A"
    radius_1_m: 0.11
    radius_2_m: 0.11
    wheel_1_mean_rad_s: 0.288
    wheel_2_mean_rad_s: 0.285
  worn_wheel_2:  # the paper's "simulation B"
    radius_1_m: 0.11
    radius_2_m: 0.09
    wheel_1_mean_rad_s: 0.286
    wheel_2_mean_rad_s: 0.360

table_6_gains:  # Table VI, straight line without external error
  A: {K: 90}
  B: {Kp: 20, Ko: 14}
  C: {Kp: 4, Ko: 3, PI: 1, K1: 1, K2: 1, C1: 1, C2: 1}

table_7_gains_with_radius_error:  # Table VII, controller C with unequal wheel radii
  - {radius_1_m: 0.11, radius_2_m: 0.11, Kp: 4, Ko: 3, K1: 1, K2: 1, C1: 1, C2: 1}
  - {radius_1_m: 0.11, radius_2_m: 0.09, Kp: 4, Ko: 3, K1: 1, K2: 1, C1: 1, C2: 0.95}
  - {radius_1_m: 0.11, radius_2_m: 0.04, Kp: 4, Ko: 3, K1: 1, K2: 1, C1: 1, C2: 0.875}

section_5_text:  # figures quoted in the discussion of Fig. 8 and 9
  a_large_x_error_interval_s: [0, 2]
  b_y_error: {peak_m: 0.56, peak_at_s: 5.7, sustained_m: 0.45}
  c_y_error_range_m: [0.19, 0.23]     # "continuously very small error of 0.19 m-0.23 m"
  c_heading_error_rad: 0.750          # "uniform orientation trajectory error of 0.750 rad"
  c_wheel_speed_rad_s: 0.288          # "nearly constant speed with 0.288 rad/s"
  c_body_velocity_m_s: 0.103
  c_best_worn_compensation: {C1: 1, C2: 0.95, radius_1_m: 0.11, radius_2_m: 0.09}
