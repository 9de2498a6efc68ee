# State of the moving support (the catenary contact point seen by the pan-head).
#
# Besides the values at the stamp t, the message can carry the samples a 4th-order
# Runge-Kutta step of the simulator needs over the step [t, t + step_dt]: the mid-step
# values (stages 2 and 3) and the end-of-step values (stage 4). All quantities are SI.

# stamp: simulation time t of the state (not wall-clock time); frame_id: unused.
std_msgs/Header header

# Integration step index k of the simulator step starting at t.
uint64 step

# Support motion at t.
float64 s           # vertical support displacement [m]
float64 s_dot       # support velocity [m/s]
float64 s_ddot      # support acceleration [m/s^2]

# RK4 stage samples of the simulator step starting at t.
float64 step_dt     # length of the step the samples below belong to [s]; 0 if not provided
float64 s_half      # displacement at t + step_dt / 2 [m]
float64 s_dot_half  # velocity at t + step_dt / 2 [m/s]
float64 s_end       # displacement at t + step_dt [m]
float64 s_dot_end   # velocity at t + step_dt [m/s]
