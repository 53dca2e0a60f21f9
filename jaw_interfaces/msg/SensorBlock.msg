# Full-rate sensor samples of one lockstep block, as DAQ drivers and audio topics publish them:
# arrays with the index of their first sample.  Element k is the sensors' sample
# first_sample_index + k, taken at the global 0.1 ms step first_step + k * step_stride
# (header.stamp is the time of element 0).  The per-sample topics carry the same values at
# the display rate.

std_msgs/Header header               # stamp: time of element 0; frame_id: unloading_device
uint64 first_sample_index            # the sensors' running counter of element 0 (1)
uint64 first_step                    # global step of element 0 (1)
uint32 step_stride                   # steps between two samples: 10000 / sample_rate_hz (1)
float64[] force_n                    # strain gauge, calibrated bite force (N)
float64[] bridge_signal_mv_per_v     # strain-gauge bridge output (mV/V)
float64[] position_m                 # lower-bar position sensor, positive = closing (m)
bool[] solenoid_holding              # true = the solenoid holds the bar at that sample
float64[] f_resistance_n             # Fresistance components as in DeviceResistance (N)
float64[] f_offset_n
float64[] f_magnet_n
float64[] f_vibration_n
float64[] f_end_n
