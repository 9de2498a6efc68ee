# State of the pantograph multibody model at one integration step of the simulator.
#
# Generalized coordinates q = (theta1, theta2, theta3, x) and their time derivatives,
# the pantograph/catenary contact force, the moving-support (catenary) state, the applied
# control force and the constraint violations of the closed kinematic loop.
# All quantities are SI.

# stamp: simulation time t of this state (not wall-clock time); frame_id: unused.
std_msgs/Header header

# Integration step index k (the state at t = t0 + k * dt).
uint64 step

# Generalized coordinates.
float64 theta1      # angle of the thrust rod (body 1) [rad]
float64 theta2      # angle of the crank (body 2); the upper arm is at theta2 - beta [rad]
float64 theta3      # angle of the lower arm (body 3) [rad]
float64 x           # vertical pan-head displacement relative to the upper-arm tip [m]

# Generalized velocities.
float64 theta1_dot  # time derivative of theta1 [rad/s]
float64 theta2_dot  # time derivative of theta2 [rad/s]
float64 theta3_dot  # time derivative of theta3 [rad/s]
float64 x_dot       # time derivative of x [m/s]

# Pantograph/catenary contact force F of eq. (88) [N]; sign convention as in
# panto_msgs/ContactForce (negative in normal operation, reference mean about -30 N).
float64 contact_force

# Moving support (catenary contact point) at t.
float64 s           # vertical support displacement [m]
float64 s_dot       # support velocity [m/s]

# Control actuator force u [N] applied over the integration step starting at this stamp
# (between pan-head and upper-arm tip; positive pushes the pan-head up), 0 when uncontrolled.
float64 u

# Constraint violations of the closed kinematic loop.
float64 constraint_pos  # norm of the loop-closure residual f(q) of eq. (64) [m]
float64 constraint_vel  # norm of the velocity-level residual A(q) q_dot [m/s]
