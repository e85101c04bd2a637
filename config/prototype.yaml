# umac_ctrl configuration for the real prototype: Turbo PMAC2 in a UMAC rack (`umac-ctrl run`).
#
# Validate with `umac-ctrl check-config config/prototype.yaml`; unknown keys are errors. Units
# are SI: sliders in m, N; turning wheels in rad, N·m; times in s unless the key says otherwise.
# Joint order everywhere (arrays, logs, reports) is the order of machine.joints.
# "required" keys must be present; every other key may be left out and then takes the default
# shown. There is no `plant` section: it describes the emulated plant and is optional for
# target umac.

machine:                     # required
  # One entry per active joint, in PMAC motor order (docs/PLANT.md "Joint order"); all keys
  # required.
  #   name             letters, digits, _; unique; names the joint in logs and reports
  #   kind             slider | wheel
  #   motor            PMAC motor number #n (1..32), unique
  #   counts_per_unit  > 0, encoder counts per joint unit (22-bit encoder: 4,194,304 counts/turn;
  #                    slider: /0.01 m lead = 419,430,400 counts/m; wheel: ×20/2π = 13,350,884.29 counts/rad)
  #   output_scale     > 0, joint force (N) / torque (N·m) at +100 % of Ixx69
  #   limits           [min, max], min < max, position in joint units; the supervisor aborts outside
  #   max_velocity     > 0, joint units/s; scales the RBF input and is a sanity limit
  joints:
    - {name: left_slider_1,  kind: slider, motor: 1, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: left_slider_2,  kind: slider, motor: 2, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: left_wheel,     kind: wheel,  motor: 3, counts_per_unit: 13350884.29, output_scale: 150.0,  limits: [-1.0, 20.0], max_velocity: 6.0}
    - {name: right_slider_1, kind: slider, motor: 4, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: right_slider_2, kind: slider, motor: 5, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: right_wheel,    kind: wheel,  motor: 6, counts_per_unit: 13350884.29, output_scale: 150.0,  limits: [-1.0, 20.0], max_velocity: 6.0}
  # The nominal mechanism (docs/PLANT.md "Parameters") of the controller's model M̂, Ĉ, Ĝ and the
  # trajectory's inverse kinematics; all keys required.
  #   link1, link2 > 0 m; slider_spacing > 0 m (x of slider 2); wheel_ratio > 0 (θ = φ / ratio);
  #   lead > 0 m/turn; reducer > 0 (wheel gear ratio)
  geometry: {link1: 0.495, link2: 0.72, slider_spacing: 0.60, wheel_ratio: 3.0, lead: 0.01, reducer: 20.0}
  #   slider > 0 kg; reflected, link1, link2, carrier, load >= 0 kg; load_com >= 0 m (load centre
  #   of mass from P); load_inertia >= 0 kg·m²; wheel_inertia > 0 kg·m²; gravity >= 0 m/s²
  masses: {slider: 4.0, reflected: 30.0, link1: 2.5, link2: 3.5, carrier: 8.0, load: 25.0, load_com: 0.10, load_inertia: 1.2, wheel_inertia: 0.46, gravity: 9.81}

controller:                  # required
  # name (required): iftstsmc | ftstsmc | ftstsmc1 | ftsmc | pd
  # The gain sets are make_controller's keyword arguments; each law's PARAMS declares them
  # (docs/CONTROL.md, "Parameters"). Each gain is a scalar or a list of 3 (one per joint of a
  # side, for both sides) or 6 (one per joint). A gain set or gain that is left out or null
  # takes the law's default (the paper's gains). Rules:
  # ftsmc: lam > 0; gamma in (0, 1); eta >= 0; ks > 0; eps > 0
  # ftstsmc: k1, k2, k3, k4 > 0; rho >= 0; alpha in (0, 1); beta > 1; eps > 0; w_law paper | uniform
  # ftstsmc1: c, k1, k2, k3, k4 > 0
  # pd: kp, kd > 0
  name: iftstsmc
  ftsmc:    {lam: 1.0, gamma: 0.66, eta: 2.0, ks: 10.0, eps: 1.0e-4}
  ftstsmc:  {k1: 1.80, k2: 1.90, k3: 18.70, k4: 6.40, rho: 2.00, alpha: 0.66, beta: 2.00, eps: 1.0e-4, w_law: paper}
  ftstsmc1: {c: 5.0, k1: 1.80, k2: 1.90, k3: 18.70, k4: 6.40}
  iftstsmc:
    k1: 3.00            # > 0; default 3.00
    k2: 2.30            # > 0; default 2.30
    k3: 56.69           # > 0; default 56.69
    k4: 229.54          # > 0; default 229.54
    alpha: 0.52         # in (0, 1); default 0.52
    beta: 1.01          # > 1; default 1.01
    eps: 1.0e-4         # > 0; joint units; floor of |e| in |e|^(α−1); default 1e-4
    w_law: paper        # paper | uniform; default paper
    use_bias: false     # true | false; false: the RBF learns F = f + D; true: the RBF learns D only; default false
    adapt: gradient     # gradient | paper; default gradient
    gamma: 500.0        # > 0; adaptation gain γ (unused for adapt: paper); default 500
    leakage: 0.0        # >= 0; σ-modification; default 0
    w_max: 1.0e4        # > 0; projection bound on ‖Ŵ_i‖; default 1e4
    width: 1.0          # > 0, per joint; Gaussian width b; default 1
    centres: null       # (m, 2) matrix: node centres in the scaled input space; null = (ξ, ξ), ξ ∈ {−1, −½, 0, ½, 1}
    q_center: null      # finite, per joint, joint units; null = middle of machine.joints[i].limits
    q_span: null        # > 0, per joint, joint units; null = half the range of the limits
    v_span: null        # > 0, per joint, joint units/s; null = machine.joints[i].max_velocity
    w0: null            # (n, m) matrix: initial weights, one row of m per joint; null = zeros
  pd: {kp: 100.0, kd: 20.0}

trajectory:                  # required
  kind: electrocoating       # required: electrocoating (the 26-s cycle of docs/PLANT.md) | csv
  csv_path: null             # csv: time + one column per joint, relative to this file; default null
  initial_error: 0.0         # joint units; emulator/simulate only (the real machine starts where it is); default 0
  t_ss: 3.0                  # s, MASSE window starts here; default 3.0
  tank_window: [3.8, 6.0]    # s, [start, end] left out of the second MASSE; default [3.8, 6.0]
  convergence_threshold: [1.0e-3, 1.0e-3, 5.0e-3]   # > 0, joint units; default [1e-3, 1e-3, 5e-3]

loop:                        # required
  # 500 Hz, not the emulator's 1 kHz: every cycle is one Ethernet round trip to the PMAC, and
  # published command latencies of older UMAC hardware reach several ms (docs/PMAC.md "Latency").
  # Raise it only after `umac-ctrl run` reports round trips well inside the 2-ms period
  # (loop.lateness_us).
  rate_hz: 500.0             # Hz, (0, 10000]; default 1000
  spin_us: 200               # µs busy-wait before each deadline after sleeping, < period; default 200
  realtime:                  # default: every key's default
    sched_fifo: true         # SCHED_FIFO when permitted (root or CAP_SYS_NICE), warned when refused; default false
    priority: 80             # 1..99; default 80
    cpu: auto                # the loop's CPU (integer), auto = the last of 2 or more (none with SCHED_FIFO), null = none; the log writer is kept off it; default auto
    mlockall: true           # lock memory so the loop never page-faults; default false
    gc_freeze: true          # gc.freeze() + gc.disable() after start-up; default true
    timer_slack_ns: 1        # ns, PR_SET_TIMERSLACK of the loop thread, >= 1; null = leave as is; default 1
    slice_us: 100            # us, the loop thread's EEVDF time slice, 100..100000 (Linux >= 6.12, no privileges needed); null = leave as is; default 100
    cpu_latency_us: 0        # us, the CPU wake-up latency requested of PM QoS (/dev/cpu_dma_latency) while the loop runs: 0 = idle CPUs poll, no C-state exit in a cycle; the unit grants the device to umac; null = leave as is; default 0

transport:                   # required
  # url (required): tcp://host:port | udp://host:port | serial:///dev/ttyX?baud=N (baud one of
  # the PMAC's I54 rates, default 38400). 192.168.0.200:1025 is the PMAC's factory address.
  url: udp://192.168.0.200:1025
  target: umac               # required: emulator | umac; run refuses an emulator, dry-run a umac
  timeout_ms: 20.0           # ms per request, > 0; default 20
  retries: 1                 # retries of idempotent reads (UDP only), 0..10; default 1

safety:                      # required
  following_error_limit: [0.02, 0.02, 0.2]  # required, > 0, joint units: |e| above aborts
  max_initial_error: [0.02, 0.02, 0.1]      # required, > 0, joint units: start-up refuses larger
  max_comm_failures: 5                      # consecutive failed exchanges before abort, >= 1; default 5
  heartbeat_var: 1000                       # P-variable (0..8191) the loop advances every cycle; default 1000
  heartbeat_echo_var: 1001                  # P-variable the watchdog PLC copies it into, != heartbeat_var; default 1001
  heartbeat_echo_max_lag: 100               # cycles the echo may lag before abort, >= 1; default 100
  watchdog_timeout_ms: 50                   # ms without heartbeat before the PLC kills the motors, > 0; default 50
  watchdog_plc: 1                           # PLC number (1..31) of firmware_programs/watchdog.pmc; default 1
  download_watchdog: true                   # download + enable the watchdog PLC at start-up; default true

logging:                     # required
  enabled: true              # write an MCAP run log; default true
  dir: runs                  # directory (relative to the working directory) of runs/<timestamp>-<controller>.mcap; default runs
  queue_size: 8192           # samples buffered between loop and writer process, >= 16; overflow is counted; default 8192
  flush_interval_s: 0.5      # s, (0, 1]: the writer flushes at least this often; default 0.5
  chunk_size: 1048576        # bytes per MCAP chunk (zstd), >= 1024; default 1048576
  live: false                # serve the log's channels live to Foxglove (--live): false, true (127.0.0.1:8765) or [HOST:]PORT; loopback unless a host is given (another host: a warning); needs '.[live]'; default false
