# Force components with which the unloading device resists the lower bar.
# All forces in N, positive = opposing jaw closing (pushing the bar back open).

std_msgs/Header header          # stamp = sample time
uint64 sample_index             # running sample counter since node start (1)
bool solenoid_holding           # true while the solenoid holds the lower bar (before release)
float64 f_resistance_n          # total resistance = sum of the components below (N)
float64 f_offset_n              # preload/offset force of the device (N)
float64 f_magnet_n              # holding force of the solenoid magnet (N)
float64 f_vibration_n           # force from device/bar vibration after release (N)
float64 f_end_n                 # end-stop force when the bar reaches the end of its travel (N)
