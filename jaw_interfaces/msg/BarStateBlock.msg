# Simulator -> device: lower-bar trajectory and bite force over one block of steps.
# Arrays have length `steps`; element k is at time t_start_s + (k + 1) * dt_s.

uint64 block_index               # index of the block (matches ResistanceBlock.block_index) (1)
float64 t_start_s                # simulation time at the start of the block (s)
float64 dt_s                     # integration step (s)
uint32 steps                     # number of steps in this block (1)
float64[] lower_bar_position_m   # lower-bar displacement at each step (m)
float64[] lower_bar_velocity_m_s # lower-bar velocity at each step (m/s)
float64[] f_output_n             # bite force on the lower bar at each step (N)

# --- added for the rig's lockstep (jaw_sim_pkg.rig.lockstep) ---
uint8 PHASE_REST=0               # subject: teeth on the bars, no recruitment
uint8 PHASE_LOADING=1            # subject builds up the bite force
uint8 PHASE_HOLDING=2            # subject holds initial_force
uint8 PHASE_RELEASED=3           # lower bar released: forward dynamics
uint8 PHASE_RELAX=4              # after the trial: the bite force ramps down
uint64 first_sample_index        # global sample index of element 0; sample n is at time n * dt_s (1)
uint32 trial_index               # trial the samples belong to, 0 before the first trial (1)
float64[] mandible_position_m    # incisor (mandible) displacement at each step (m)
float64[] mandible_velocity_m_s  # incisor (mandible) velocity at each step (m/s)
uint8[] subject_phase            # the subject's phase at each step, one of PHASE_* (1)
uint64 run_id                    # random id of the rig run; the device ignores other runs' blocks (1)
