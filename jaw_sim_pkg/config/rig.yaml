# Defaults of the `rig` executable (jaw_sim_pkg.rig.config.SPECS), in its CLI units.
# Use, from the repository root (after source ros2_ws/env.sh):
#   rig --ros-args --params-file jaw_sim_pkg/config/rig.yaml -p initial_force:=80
# or, on a full ROS 2 installation (the Docker image), the installed copy:
#   ros2 run jaw_sim_pkg rig --ros-args \
#       --params-file $(ros2 pkg prefix jaw_sim_pkg)/share/jaw_sim_pkg/config/rig.yaml
# (generated from rig/config.py; a value here overrides the built-in default)
/**:
  ros__parameters:
    # static bite force (Fstart) the subject builds up and holds before the release [N]
    initial_force: 100.0
    # incisor opening during the static bite [mm]
    mouth_opening: 33.5
    # free travel of the lower bar from release to its end stop [mm]
    travel_distance: 3.7
    # co-contraction force of the openers (default: the model's tuned Fopeners) [N]
    # opener_force: (unset: the model's tuned value, which the fit may change)
    # the jaw moves without the lower bar
    free_jaw: false
    # sensor sample rate; must be 10000/k Hz so samples fall on the 0.1 ms steps [Hz]
    sample_rate_hz: 10000
    # rate of /jaw/state (10000/k Hz); the sensors run at sample_rate_hz [Hz]
    state_rate_hz: 1000
    # rate of the per-sample sensor topics (sample_rate_hz / k); every sample at the full rate goes in /rig/sensor_block [Hz]
    display_rate_hz: 1000
    # sensor imperfections on (noise, low-pass, quantization, calibration)
    noise: false
    # seed of every random stream
    seed: 0
    # the device arms itself at initial_force at each trial start
    auto_trigger: false
    # trials to run before the rig exits
    trials: 1
    # start trials by themselves (false: wait for /rig/start_trial)
    autostart: true
    # pace simulated time to the wall clock (false: as fast as possible)
    realtime: true
    # MCAP file to write ("" = bags/<timestamp>_<condition>.mcap, "none" = no recording)
    bag_path: ""
    # replace an existing file at bag_path (false: refuse to start)
    overwrite: false
    # topics the recorder writes
    topics: ["/rig/sensor_block", "/sensors/strain_gauge", "/sensors/lower_bar_position", "/device/resistance", "/jaw/state", "/rig/events", "/rig/trial_condition", "/clock", "/rig/bar_state_block", "/rig/resistance_block"]
    # lockstep block while the solenoid holds the bar (10 = 1 ms) [steps]
    block_steps: 10
    # lockstep block after the release, where Fresistance changes within 1 ms [steps]
    released_block_steps: 1
    # rate at which the subject builds up (and after the trial lowers) the bite force [N/s]
    ramp_rate: 500.0
    # RMS of the subject's physiological tremor (8-12 Hz) on the bite force [N]
    tremor: 0.0
    # recording after the lower bar reached its end stop (as model.simulate) [ms]
    after_impact: 10.0
    # longest time after release before the trial ends without an impact [ms]
    max_release: 200.0
    # strain-gauge white noise (standard deviation) when noise is on [N]
    gauge_noise: 0.2
    # first-order low-pass of the strain-gauge amplifier when noise is on [Hz]
    gauge_bandwidth: 2000.0
    # calibration gain error of the strain gauge when noise is on (1 = exact)
    gauge_gain: 1.0
    # calibration offset of the strain gauge when noise is on [N]
    gauge_offset: 0.0
    # position-sensor white noise (standard deviation) when noise is on [mm]
    position_noise: 0.002
    # position-sensor quantization step when noise is on (0 = none) [mm]
    position_resolution: 0.001
    # serve the live topics to Foxglove on a WebSocket (127.0.0.1 only)
    live_view: false
    # port of the live view's WebSocket server (0 = any free port)
    live_view_port: 8765
