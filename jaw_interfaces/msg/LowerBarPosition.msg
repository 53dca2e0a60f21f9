# One sample of the lower-bar displacement sensor. Units: SI (m).

std_msgs/Header header          # stamp = sample time, frame_id = sensor
uint64 sample_index             # running sample counter since node start (1)
float64 position_m              # lower-bar displacement from its held position, positive = closing direction (m)
