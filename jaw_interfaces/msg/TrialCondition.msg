# Conditions of one unloading trial. Units: SI.

float64 initial_force_n           # static bite force held before release (N)
float64 mouth_opening_m           # incisor opening during the static bite (m)
float64 travel_distance_m         # free travel of the lower bar after release until the end stop (m)
float64 opener_force_n            # jaw-opener (co-contraction) force during the static bite (N)
bool free_jaw                     # true = jaw moves without the lower bar attached
string label                      # free-text label of the condition, e.g. "100N_cocontraction"
bool opener_force_pinned          # true = the condition sets opener_force_n; false = it is the
                                  # subject's own co-contraction (the model's), given for reference
