# Full state of the jaw model at one sample. Units: SI.
# closer_* = jaw-closing muscle group (muscle model 1), opener_* = jaw-opening group (muscle model 2).
# Positions/velocities: positive = closing direction.

std_msgs/Header header            # stamp = simulation time
uint64 sample_index               # running sample counter since node start (1)
float64 f_output_n                # bite force at the incisors on the lower bar (N)

float64 closer_active_force_n     # active (contractile) fibre force, closer (N)
float64 closer_passive_force_n    # passive (parallel elastic) fibre force, closer (N)
float64 closer_tendon_force_n     # tendon (series elastic) force, closer (N)
float64 closer_fibre_length_m     # muscle fibre length, closer (m)
float64 closer_fibre_velocity_m_s # fibre lengthening velocity, closer (m/s; negative = shortening)
float64 closer_tendon_length_m    # tendon length, closer (m)
float64 closer_tendon_velocity_m_s # tendon lengthening velocity, closer (m/s)
float64 closer_recruitment        # activation/recruitment level, closer (1, dimensionless 0..1)

float64 opener_active_force_n     # active (contractile) fibre force, opener (N)
float64 opener_passive_force_n    # passive (parallel elastic) fibre force, opener (N)
float64 opener_tendon_force_n     # tendon (series elastic) force, opener (N)
float64 opener_fibre_length_m     # muscle fibre length, opener (m)
float64 opener_fibre_velocity_m_s # fibre lengthening velocity, opener (m/s; negative = shortening)
float64 opener_tendon_length_m    # tendon length, opener (m)
float64 opener_tendon_velocity_m_s # tendon lengthening velocity, opener (m/s)
float64 opener_recruitment        # activation/recruitment level, opener (1, dimensionless 0..1)

float64 mandible_position_m       # incisor (mandible) displacement from the static-bite position (m)
float64 mandible_velocity_m_s     # incisor (mandible) velocity (m/s)
float64 lower_bar_position_m      # lower-bar displacement from its held position (m)
float64 lower_bar_velocity_m_s    # lower-bar velocity (m/s)
