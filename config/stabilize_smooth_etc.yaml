scenario: stabilize_smooth_etc
description: 'stabilize_etc with a slower excitation, omega_g = 0.5 rad/s in (59), and a slower, stronger excitation filter (57) (C_delta = 1.5, k_delta = 2.5): a smoother stabilization, half the sign changes a minute of the inputs'
base: stabilize_etc.yaml          # the file beside this one
gains:                            # the rest of the thesis's gains (thesis.yaml) stay
  omega_g: 0.5                    # rad/s: g'' = -k_g u_d^2 g' - omega_g^2 g (thesis: 1)
  C_delta: 1.5                    # (57)'s double pole (thesis: 2)
  k_delta: 2.5                    # (57)'s forcing gain (thesis: 1.8)
