# Device -> simulator lockstep coupling for one block of integration steps.
# The simulator evaluates the device resistance within the block by the linearisation
#   f(x, v) = f_resistance_n + df_dx_n_per_m * (x - x_ref_m) + df_dv_n_s_per_m * (v - v_ref_m_s)
# Units: SI, positions/velocities positive = closing direction.

uint64 block_index           # index of the block this resistance applies to (1)
float64 t_start_s            # simulation time at the start of the block (s)
float64 f_resistance_n       # device resistance at the reference state (N)
float64 df_dx_n_per_m        # stiffness of the resistance, d f / d x (N/m)
float64 df_dv_n_s_per_m      # damping of the resistance, d f / d v (N*s/m)
float64 x_ref_m              # lower-bar reference position of the linearisation (m)
float64 v_ref_m_s            # lower-bar reference velocity of the linearisation (m/s)
bool solenoid_holding        # true = solenoid holds the bar during this block

# --- added for the rig's lockstep (jaw_sim_pkg.rig.lockstep) ---
# Full linearisation inside the block (t_rel = time since the release):
#   f = f_resistance_n + df_dx (x - x_ref) + df_dv (v - v_ref) + df_dt (t_rel - t_ref)
# Before this block starts, the simulator rolls the previous block back to
# rollback_sample_index (if >= 0) and applies `command` at that sample.
uint8 COMMAND_NONE=0             # continue
uint8 COMMAND_START_TRIAL=1      # the subject starts loading after rollback_sample_index (condition below)
uint8 COMMAND_RELEASE=2          # the solenoid releases the lower bar at rollback_sample_index
uint8 COMMAND_RELAX=3            # trial done at rollback_sample_index: bar re-latched, subject relaxes
uint8 COMMAND_STOP=4             # last trial done at rollback_sample_index: no further block
uint64 first_sample_index        # global sample index of the block's first step (1)
uint32 steps                     # number of steps of this block (1)
float64 df_dt_n_per_s            # time derivative of the resistance, d f / d t_rel (N/s)
float64 t_ref_s                  # reference time since release of the linearisation (s)
int64 rollback_sample_index      # -1: keep the whole previous block; else its last valid sample (1)
uint8 command                    # one of COMMAND_* (1)
uint32 trial_index               # trial this block belongs to (1)
jaw_interfaces/TrialCondition condition   # with COMMAND_START_TRIAL: the trial's condition (SI)
uint64 run_id                # the rig run this reply belongs to (its BarStateBlock's run_id) (1)
