# One control step of a tracking controller (Wu, Cen & Ho, Appl. Sci. 2022, 12, 9605).
# Arrays are per joint, in the order of joint_names. Torques in N m, angles in rad.
# Layout 2 (issue 10): the law's internals are named terms (term_names, terms), so any
# plugin law's terms are recorded; layout 1 had one fixed field per paper term.
# The paper's four laws report, in this order:
#   sliding_surface  s, Eq. 28 (zero for PID)
#   u_eq             equivalent control, Eqs. 31/45 (PID: the whole PID torque)
#   u_nn             ARBNN compensation -M0 N_hat, Eq. 35
#   u_tde            TDE compensation -M0 Delta_hat, Eq. 43
#   u_r              switching control -M0 k sign(s), Eqs. 32/45
#   tde_estimate     Delta_hat, Eq. 42 [rad/s^2]
#   nn_output        N_hat, Eq. 35 [rad/s^2]
# Their torque parts add up: effort = u_eq + u_nn + u_tde + u_r.
std_msgs/Header header            # stamp = stamp of the JointState this step answers
string controller_type            # the law's plugin name: pid | nftsmc | nftsmc_tde | nftsmc_arbnn | ...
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
float64[] effort                  # commanded torque U, before backlash
string[] term_names               # the law's internal terms, named by its plugin (see below)
float64[] terms                   # their values, term-major: terms[i * len(joint_names) + j] = term i, joint j
float64 nn_weight_norm            # norm of the law's adaptive weights (W_hat, Eq. 52); 0 if none
float64[] nn_weights              # the weights flattened (W_hat row-major, hidden x joints); empty if none
