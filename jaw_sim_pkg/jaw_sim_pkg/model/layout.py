"""
Index layout of the state vector, the auxiliary vector, the ablation flags and the outputs.

The kernels work on flat float64 vectors; these constants name their slots.
"""

# --- state vector (SI): displacements are positive in the closing direction
MANDIBLE_POSITION = 0      # m, from the static bite position
MANDIBLE_VELOCITY = 1      # m/s
LOWER_BAR_POSITION = 2     # m, from the held position
LOWER_BAR_VELOCITY = 3     # m/s
CLOSER_FIBRE_LENGTH = 4    # m
CLOSER_FIBRE_VELOCITY = 5  # m/s, lengthening positive (velocity of the internal mass)
OPENER_FIBRE_LENGTH = 6    # m
OPENER_FIBRE_VELOCITY = 7  # m/s
N_STATE = 8

# --- auxiliary vector: the trial's condition and quantities fixed at the static equilibrium
FSTART = 0                  # N
MOUTH_OPENING = 1           # m
TRAVEL = 2                  # m
OPENER_FORCE = 3            # N
FLAGS = 4                   # bitmask of ablation flags, stored as float
RELEASED = 5                # 1 after the solenoid released (free jaw: after the bite ended)
CLOSER_MTU_STATIC = 6       # m, closer muscle length at the static bite
OPENER_MTU_STATIC = 7       # m
CLOSER_RECRUITMENT = 8      # 1
OPENER_RECRUITMENT = 9      # 1
SUSPENSION_PRECOMPRESSION = 10  # m
CLOSER_VMAX = 11            # m/s at this recruitment
OPENER_VMAX = 12            # m/s
CLOSER_K = 13               # 1, Hill curvature
OPENER_K = 14
RESISTANCE_MODE = 15        # 0: exact device model; 1: linearized block coupling (rig)
RES_F0 = 16                 # N, linearized Fresistance at the block start
RES_DFDX = 17               # N/m
RES_DFDV = 18               # N s/m
RES_DFDT = 19               # N/s
RES_X0 = 20                 # m
RES_V0 = 21                 # m/s
RES_T0 = 22                 # s since release
T_RELEASE = 23              # s, simulated time of the release
CLOSER_TENDON_RIGID_LENGTH = 24  # m, length of a rigid closer sheet (ablation)
CLOSER_FIBRE_STATIC = 25   # m, closer fibre length at the static bite
OPENER_FIBRE_STATIC = 26   # m
# time tables for plug-in mechanisms (jaw_sim_pkg.mechanisms.base): from the release on, every
# TABLE_DT_S, an external force on the mandible (N, opening positive) and multipliers of the
# closer and opener recruitment; beyond the table its last value holds
HAS_TABLES = 27            # 1 when the tables below are in use
TABLE_DT_S = 28            # s between table entries
TABLE_LEN = 160
TABLE_FORCE = 29                               # N, TABLE_LEN entries
TABLE_CLOSER_GAIN = TABLE_FORCE + TABLE_LEN    # 1
TABLE_OPENER_GAIN = TABLE_CLOSER_GAIN + TABLE_LEN
N_AUX = TABLE_OPENER_GAIN + TABLE_LEN

# --- ablation flags
NO_ACTIVE_FORCE_LENGTH = 1
NO_FORCE_VELOCITY = 2
RIGID_CLOSER_TENDON = 4
FREE_JAW = 8

ABLATIONS = {
    'no_active_force_length': NO_ACTIVE_FORCE_LENGTH,
    'no_force_velocity': NO_FORCE_VELOCITY,
    'rigid_closer_tendon': RIGID_CLOSER_TENDON,
}

# --- recorded channels (one row per output sample)
CHANNELS = (
    'time_s', 'f_output_n', 'f_resistance_n', 'f_offset_n', 'f_magnet_n', 'f_vibration_n',
    'f_end_n', 'mandible_position_m', 'mandible_velocity_m_s', 'lower_bar_position_m',
    'lower_bar_velocity_m_s',
    'closer_active_force_n', 'closer_passive_force_n', 'closer_tendon_force_n',
    'closer_fibre_length_m', 'closer_fibre_velocity_m_s', 'closer_tendon_length_m',
    'closer_tendon_velocity_m_s', 'closer_isometric_active_force_n',
    'opener_active_force_n', 'opener_passive_force_n', 'opener_tendon_force_n',
    'opener_fibre_length_m', 'opener_fibre_velocity_m_s', 'opener_tendon_length_m',
    'opener_tendon_velocity_m_s', 'opener_isometric_active_force_n',
    'mandible_acceleration_m_s2', 'released', 'closer_recruitment', 'opener_recruitment',
)
CH = {name: i for i, name in enumerate(CHANNELS)}
N_CHANNELS = len(CHANNELS)
