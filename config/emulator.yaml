# umac_ctrl configuration for the embedded emulator (the `dry-run` default).
#
# Every key is validated by `umac-ctrl check-config`; unknown keys are errors. Units are SI:
# sliders in m, N; turning wheels in rad, N·m; times in s unless the key says otherwise.
# Joint order everywhere (arrays, logs, reports) is the order of machine.joints.

machine:
  # One entry per active joint, in PMAC motor order (PLANT.md).
  #   kind             slider | wheel
  #   motor            PMAC motor number #n (1..32), unique
  #   counts_per_unit  encoder counts per joint unit (22-bit encoder: 4,194,304 counts/turn;
  #                    slider: /0.01 m lead = 419,430,400 counts/m; wheel: ×20/2π counts/rad)
  #   output_scale     joint force/torque at +100 % of Ixx69 (amplifier current limit)
  #   limits           [min, max] position in joint units; the supervisor aborts outside
  #   max_velocity     > 0, joint units/s; used to scale the RBF input and as a sanity limit
  joints:
    - {name: left_slider_1,  kind: slider, motor: 1, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: left_slider_2,  kind: slider, motor: 2, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: left_wheel,     kind: wheel,  motor: 3, counts_per_unit: 13350629.15, output_scale: 150.0,  limits: [-1.0, 20.0], max_velocity: 6.0}
    - {name: right_slider_1, kind: slider, motor: 4, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: right_slider_2, kind: slider, motor: 5, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: right_wheel,    kind: wheel,  motor: 6, counts_per_unit: 13350629.15, output_scale: 150.0,  limits: [-1.0, 20.0], max_velocity: 6.0}
  # The nominal mechanism (PLANT.md): what the controller's model M̂, Ĉ, Ĝ and the trajectory's
  # inverse kinematics believe. The emulated plant perturbs it by plant.model_error.
  #   link1/link2 m, slider_spacing m (x of slider 2), wheel_ratio θ = φ / wheel_ratio,
  #   lead m/turn, reducer wheel gear ratio; masses kg, load_com m, inertias kg·m², gravity m/s²
  geometry: {link1: 0.495, link2: 0.72, slider_spacing: 0.60, wheel_ratio: 3.0, lead: 0.01, reducer: 20.0}
  masses: {slider: 4.0, reflected: 30.0, link1: 2.5, link2: 3.5, carrier: 8.0, load: 25.0, load_com: 0.10, load_inertia: 1.2, wheel_inertia: 0.46, gravity: 9.81}

controller:
  # Which law runs: iftstsmc | ftstsmc | ftstsmc1 | ftsmc | pd. The gain sets below are the
  # keyword arguments of make_controller (CONTROL.md); each gain is a scalar or a list of one
  # value per joint. Defaults are the paper's gains.
  name: iftstsmc
  ftsmc:    {lam: 1.0, gamma: 0.66, eta: 2.0, ks: 10.0, eps: 1.0e-4}
  ftstsmc:  {k1: 1.80, k2: 1.90, k3: 18.70, k4: 6.40, rho: 2.00, alpha: 0.66, beta: 2.00, eps: 1.0e-4, w_law: paper}
  ftstsmc1: {c: 5.0, k1: 1.80, k2: 1.90, k3: 18.70, k4: 6.40}
  iftstsmc:
    k1: 3.00
    k2: 2.30
    k3: 56.69
    k4: 229.54
    alpha: 0.52
    beta: 1.01
    eps: 1.0e-4
    w_law: paper        # paper | uniform
    use_bias: false     # false: the RBF learns F = f + D; true: the RBF learns D only
    adapt: gradient     # gradient | paper
    gamma: 500.0        # adaptation gain γ (unused for adapt: paper)
    leakage: 0.0        # σ-modification
    w_max: 1.0e4        # projection bound on ‖Ŵ_i‖
    width: 1.0          # Gaussian width b
    # centres: (m, 2) node centres in the scaled input space; null = (ξ, ξ), ξ ∈ {−1, −½, 0, ½, 1}
    centres: null
    # q_center / q_span / v_span: RBF input scaling per joint; null = from machine.joints
    # (centre and half-range of limits, max_velocity)
    q_center: null
    q_span: null
    v_span: null
    w0: null            # initial weights (n, m); null = zeros
  pd: {kp: 100.0, kd: 20.0}

trajectory:
  # kind: electrocoating (the 26-s cycle of PLANT.md) | csv (csv_path: time + one column per joint)
  kind: electrocoating
  csv_path: null
  # Initial tracking error per joint (joint units); a list of 3 applies to both sides.
  initial_error: [0.005, 0.005, 0.02]
  # Metric windows (CONTROL.md): MASSE over t >= t_ss, and a second MASSE leaving out tank_window.
  t_ss: 3.0
  tank_window: [3.8, 6.0]
  # Convergence time: first t after which |e| stays below this (list of 3 = both sides).
  convergence_threshold: [1.0e-3, 1.0e-3, 5.0e-3]

loop:
  rate_hz: 1000.0       # control rate; lower it for links whose round trip exceeds the period
  spin_us: 200          # busy-wait this long before each deadline after sleeping
  realtime:
    sched_fifo: false   # SCHED_FIFO when permitted (root or CAP_SYS_NICE); warned when refused
    priority: 80        # 1..99
    cpu: null           # pin the loop to this CPU (int), null = no affinity
    mlockall: false     # lock memory to avoid page faults
    gc_freeze: true     # gc.freeze() + gc.disable() after start-up
    timer_slack_ns: 1   # PR_SET_TIMERSLACK for the loop thread; null = leave as is

transport:
  # tcp://host:port | udp://host:port | serial:///dev/ttyX?baud=38400 | sim://
  # For dry-run, port 0 means "the port the started emulator picked".
  url: udp://127.0.0.1:0
  target: emulator      # emulator | umac: run refuses an emulator, dry-run refuses a umac
  timeout_ms: 20.0      # per request
  retries: 1            # retries of idempotent reads (UDP only)

safety:
  following_error_limit: [0.02, 0.02, 0.2]   # |e| above this aborts (list of 3 = both sides)
  max_initial_error: [0.02, 0.02, 0.1]       # start-up refuses larger errors
  max_comm_failures: 5                       # consecutive failed exchanges before abort
  heartbeat_var: 1000                        # P-variable the loop advances every cycle
  heartbeat_echo_var: 1001                   # P-variable the watchdog PLC copies it into
  heartbeat_echo_max_lag: 100                # cycles the echo may lag before abort
  watchdog_timeout_ms: 50                    # PLC kills the motors after this long without heartbeat
  watchdog_plc: 1                            # PLC number of firmware_programs/watchdog.pmc
  download_watchdog: true                    # download + enable the watchdog PLC at start-up

logging:
  enabled: true
  dir: runs             # default --log is runs/<timestamp>-<controller>.mcap
  queue_size: 8192      # samples buffered between loop and writer process; overflow is counted
  flush_interval_s: 0.5 # writer flushes at least this often (a crash loses at most this)
  chunk_size: 1048576   # bytes per MCAP chunk (zstd)

plant:
  # The reference plant of PLANT.md (emulator and simulate only). Vary it for robustness
  # studies; never tune it to favour a controller.
  seed: 0
  uncertainty_scale: 1.0        # κ: multiplies friction, external disturbance and bath forces
  coupling: {k_lin: 5.0e4, c_lin: 1.0e3, k_rot: 1.0e4, c_rot: 100.0}
  friction: {slider_viscous: 80.0, slider_coulomb: 30.0, slider_vs: 0.005, wheel_viscous: 0.1, wheel_coulomb: 0.3, wheel_vs: 0.01}
  disturbance:
    slider_amp: [10.0, 5.0]      # N, at slider_freq
    slider_freq: [2.0, 7.3]      # rad/s
    slider2_phase: 1.0           # rad, phase shift of slider 2's disturbance
    wheel_amp: 0.2               # N·m
    wheel_freq: 3.0              # rad/s
    noise_std: 0.0               # band-limited noise on every joint (N or N·m), seeded
    noise_bandwidth_hz: 5.0
  bath: {surface_z: -0.88, width: 0.02, buoyancy: 40.0, density: 1050.0, drag_area: 0.3, slam: 150.0, slam_tau: 0.15, rot_drag_quad: 1.0, rot_drag_lin: 0.5}
  model_error: {load: 0.05, link1: 0.10, link2: -0.10, inertia: 0.10}
  drives: {screw_efficiency: 0.9, dac_bits: 16}
  encoders: {bits: 22}
  servo_hz: 2258.6              # emulator servo clock (I10 follows from it)
  command_latency_us: 0.0       # emulator: extra delay before a reply
  command_jitter_us: 0.0
