# A state change of the trial sequence.

uint8 LOADING=0      # subject builds up the static bite force; value = current force (N)
uint8 ARMED=1        # solenoid armed with a release threshold; value = threshold_n (N)
uint8 RELEASED=2     # solenoid released the lower bar; value = bite force at release (N)
uint8 IMPACT=3       # lower bar reached the end stop; value = impact velocity (m/s)
uint8 TRIAL_DONE=4   # trial finished and recorded; value = peak bite force after release (N)

std_msgs/Header header   # stamp = time of the event
uint8 event              # one of the constants above
uint32 trial_index       # running trial counter since node start (1)
float64 value            # event-dependent value, unit as listed at each constant above
string detail            # human-readable detail (free text)

# --- added for the rig's lockstep (jaw_sim_pkg.rig.lockstep) ---
uint64 sample_index      # global simulation sample at which the event took effect (time = sample_index * 0.1 ms) (1)
bool by_service          # true = caused by a service call (arm/release/start), false = by the rig itself
