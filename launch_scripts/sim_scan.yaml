# The whole sononav graph on the simulated robot (DESIGN.md §2): the hardware-free scan.
#
#   SONONAV_PHANTOM=data/demo/phantom/phantom.mha SONONAV_BAG=data/demo/scan.mcap \
#     sononav launch launch_scripts/sim_scan.yaml
#
# then send goals with `sononav acquire psl psap tsp` (launch_scripts/demo.sh does all of it).
# ROS_DOMAIN_ID comes from the caller's environment.
env:
  ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
  ROS_LOCALHOST_ONLY: "1"
  # One thread per libtorch node: several OpenMP pools on 2 cores spin against each other.
  OMP_NUM_THREADS: "1"
stop_timeout_s: 10
nodes:
  # The simulated iiwa with the probe on the virtual patient: /lbr/command/wrench in,
  # /lbr/state and /us/image_raw (30 Hz) out.
  - name: sim_probe
    binary: sim_probe
    params:
      mode: robot
      volume: "${SONONAV_PHANTOM}"
      # 100 Hz robot state (the real iiwa's FRI runs at 500 Hz on its own machine): this
      # graph shares 2 cores among nine processes and a recorder.
      state_rate_hz: 100.0
  # Target poses → joint-space impedance commands at 500 Hz; /probe/pose from the joints.
  # Repositioning jumps across the patient, so the guard allows 15 cm steps here.
  - name: impedance_command
    binary: impedance_command
    params:
      guard.max_step_m: 0.15
      # A loaded 2-core machine delays the simulated state by more than the real robot's
      # 0.1 s now and then; the hardware default stays 0.1 s.
      guard.state_timeout_s: 0.25
  # The frame grabber's role: /us/image_raw → /us/image (mono8 150×150 at 0.5 mm).
  - name: us_image
    binary: us_image
    params:
      source: relay
  # The live confidence map (reduced-accuracy mode: the reward is not needed at run time).
  - name: confidence_map
    binary: confidence_map
    params:
      downsample: 2
  # SonoQNet for each view; the coordinator's status picks the active one.
  - name: rl_policy
    binary: rl_policy
    params:
      # Policy stem with {view} (empty = the shipped models/rl_policy/v2/{view}_asr).
      policy: "${SONONAV_POLICY:-}"
  # The view classifier (v2_cpu_nomsf weights; parameter `weights` picks others).
  - name: view_recognizer
    binary: view_recognizer
    params:
      # Model stem (empty = the shipped v2_cpu_nomsf).
      weights: "${SONONAV_RECOGNIZER:-}"
  # The dual-agent state machine behind /scan/acquire_view.
  - name: coordinator
    binary: coordinator
    params:
      volume: "${SONONAV_PHANTOM}"
      # Ground-truth views drawn on /viz/markers (a phantom's views.yaml; empty = none).
      views: "${SONONAV_VIEWS:-}"
      # The checks after each search, beyond the paper (lc, ml, fp joined by +, as in
      # `sononav evaluate --method rl+asr+dl+lc+ml+fp`; empty = the paper's workflow). Their
      # plans are calibrated on the v2 patients; each sweep image is a robot move.
      checks: "${SONONAV_CHECKS:-}"
      # Impedance control leaves the probe up to ~1.3 mm off a tilted target (5 N / 2000 N/m).
      scan.arrive_mm: 1.5
      scan.arrive_deg: 1.0
      scan.settle_s: 0.1
      scan.arrive_timeout_s: 8.0
      scan.stale_s: 0.5
  # Everything on DESIGN.md §2's topic table into one MCAP bag.
  - name: recorder
    binary: sononav
    args: [bag, record, -o, "${SONONAV_BAG}", --all]
  # The live view: every topic above over Foxglove's WebSocket protocol on 127.0.0.1 (open
  # ws://127.0.0.1:8765 in the Foxglove app with launch_scripts/foxglove_layout.json). A topic
  # is read from DDS only while a client subscribes to it.
  - name: foxglove
    binary: sononav
    args: [foxglove, --port, "${SONONAV_FOXGLOVE_PORT:-8765}"]
