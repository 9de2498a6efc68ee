# Pantograph/catenary contact force F of the paper's eq. (88).
#
#   F = -k3 (H0 + s - y_panhead) - r3 (s_dot - y_panhead_dot)
#
# with k3 [N/m] and r3 [N s/m] the contact stiffness and damping, H0 [m] the reference height
# of the moving support, s, s_dot its displacement and velocity, and y_panhead, y_panhead_dot
# the pan-head height and vertical velocity.
#
# Sign convention: F is negative in normal operation (the pan-head is pressed against the
# contact wire); in the paper's reference case the mean contact force is about -30 N.
# F >= 0 means the nominal contact preload is lost (contact loss).

# stamp: simulation time t of the force (not wall-clock time); frame_id: unused.
std_msgs/Header header

# Integration step index k of the simulator.
uint64 step

# Contact force F of eq. (88) [N].
float64 force
