# Command of the control actuator acting between the pan-head and the upper-arm tip.

# stamp: simulation time of the integration step the command is for (not wall-clock time);
# frame_id: unused.
std_msgs/Header header

# Integration step index k the command is for (applied over [t_k, t_k + dt]).
uint64 step

# Actuator force u [N]; positive pushes the pan-head up, away from the upper-arm tip.
float64 force

# Commanded uplift force of the pneumatic lifting actuator, the paper's p1 made an input [N]
# (panto_sim.model.uplift: clamped to the simulator's limits, applied through a first-order
# lag). A finite value > 0 sets the lag's target from this step on; 0 (the default, so every
# publisher that does not know the field) or NaN means "not commanded": the target stays the
# last commanded one, and until a first command p1 keeps its parameter value.
float64 uplift
