# One sample of the strain gauge in the upper bar of the unloading device.
# Units: SI (N), bridge signal in mV/V (bridge output per volt of excitation).

std_msgs/Header header          # stamp = sample time (sim or wall clock), frame_id = sensor
uint64 sample_index             # running sample counter since node start (1)
float64 force_n                 # calibrated bite force on the bar, positive = compressive/closing (N)
float64 bridge_signal_mv_per_v  # raw bridge output before calibration (mV/V)
