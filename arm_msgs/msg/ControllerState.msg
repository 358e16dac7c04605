# One control step of a tracking controller (Wu, Cen & Ho, Appl. Sci. 2022, 12, 9605).
# Arrays are per joint, in the order of joint_names. Torques in N m, angles in rad.
# The effort parts are torque contributions that add up: effort = u_eq + u_nn + u_tde + u_r.
std_msgs/Header header            # stamp = stamp of the JointState this step answers
string controller_type            # pid | nftsmc | nftsmc_tde | nftsmc_arbnn
uint64 step                       # index of the answered state since the controller started
float64 dt                        # seconds between this state and the previous one (from stamps)
string[] joint_names
float64[] position                # measured q
float64[] velocity                # velocity by backward difference of q
float64[] reference_position      # qd
float64[] reference_velocity      # qd'
float64[] reference_acceleration  # qd''
float64[] error                   # e = q - qd
float64[] velocity_error          # e' = v - qd'
float64[] sliding_surface         # s, Eq. 28 (zero for PID)
float64[] effort                  # commanded torque U, before backlash
float64[] u_eq                    # equivalent control, Eqs. 31/45 (PID: the whole PID torque)
float64[] u_nn                    # ARBNN compensation -M0 N_hat, Eq. 35
float64[] u_tde                   # TDE compensation -M0 Delta_hat, Eq. 43
float64[] u_r                     # switching control -M0 k sign(s), Eqs. 32/45
float64[] tde_estimate            # Delta_hat, Eq. 42 [rad/s^2]
float64[] nn_output               # N_hat, Eq. 35 [rad/s^2]
float64 nn_weight_norm            # Frobenius norm of W_hat, Eq. 52
float64[] nn_weights              # W_hat flattened row-major (hidden x joints); empty if no NN
