# umac_ctrl configuration: the emulator config with an ASYMMETRIC plant (issue 16), the study
# case of docs/asymmetric-study.md. Everything except plant.asymmetry is config/emulator.yaml
# as it stands (the same machine, gains, trajectory and reference plant); the key rules are
# documented there. The gains stay the symmetric plant's: nothing here is tuned, neither the
# plant to favour a controller nor a controller to this plant.
#
# Why these values (plausible for a conveyor hanger, not measured):
#   - com_offset 0.05 m: a car body is not centred on its hanger; 5 cm towards the left over a
#     2-m rod puts 5 % more of the car body on the left side and 5 % less on the right.
#   - friction_scale [1.0, 1.1]: the right side's lead screws and wheel run 10 % stiffer.
#   - drive_gain [1.0, 0.9]: the right side's amplifiers deliver 10 % less force per command.
#   - disturbance_phase [0, π/2]: the right side's disturbances run a quarter period (of every
#     sine) ahead of the left's, so the two sides are no longer pushed in step.
# With these the connecting rod carries load (it carries none on the symmetric plant) and
# left and right differ on every joint pair.
#
# Run it:  umac-ctrl simulate --config config/asymmetric.yaml --compare [--uncertainty-scale 10]
#          umac-ctrl simulate --config config/asymmetric.yaml --compare --runs 64 [--asymmetry-spread 0.1]

machine:                     # required
  # One entry per active joint, in PMAC motor order (docs/PLANT.md "Joint order"); all keys
  # required.
  #   name             letters, digits, _; unique; names the joint in logs and reports
  #   kind             slider | wheel
  #   motor            PMAC motor number #n (1..32), unique
  #   counts_per_unit  > 0, encoder counts per joint unit (22-bit encoder: 4,194,304 counts/turn;
  #                    slider: /0.01 m lead = 419,430,400 counts/m; wheel: ×20/2π = 13,350,884.29 counts/rad)
  #   output_scale     > 0, joint force (N) / torque (N·m) at +100 % of Ixx69 (amplifier current limit)
  #   limits           [min, max], min < max, position in joint units; the supervisor aborts outside
  #   max_velocity     > 0, joint units/s; used to scale the RBF input and as a sanity limit
  joints:
    - {name: left_slider_1,  kind: slider, motor: 1, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: left_slider_2,  kind: slider, motor: 2, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: left_wheel,     kind: wheel,  motor: 3, counts_per_unit: 13350884.29, output_scale: 150.0,  limits: [-1.0, 20.0], max_velocity: 6.0}
    - {name: right_slider_1, kind: slider, motor: 4, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: right_slider_2, kind: slider, motor: 5, counts_per_unit: 419430400.0, output_scale: 3000.0, limits: [0.15, 0.57], max_velocity: 0.30}
    - {name: right_wheel,    kind: wheel,  motor: 6, counts_per_unit: 13350884.29, output_scale: 150.0,  limits: [-1.0, 20.0], max_velocity: 6.0}
  # The nominal mechanism (docs/PLANT.md "Parameters"): what the controller's model M̂, Ĉ, Ĝ and the
  # trajectory's inverse kinematics believe. The emulated plant perturbs it by plant.model_error.
  # All required.
  #   link1, link2 > 0 m; slider_spacing > 0 m (x of slider 2); wheel_ratio > 0 (θ = φ / ratio);
  #   lead > 0 m/turn; reducer > 0 (wheel gear ratio)
  geometry: {link1: 0.495, link2: 0.72, slider_spacing: 0.60, wheel_ratio: 3.0, lead: 0.01, reducer: 20.0}
  #   slider > 0 kg; reflected (screw + rotor), link1, link2, carrier (at P), load >= 0 kg;
  #   load_com >= 0 m (load centre of mass from P); load_inertia >= 0 kg·m²;
  #   wheel_inertia > 0 kg·m² (J_φ); gravity >= 0 m/s²
  masses: {slider: 4.0, reflected: 30.0, link1: 2.5, link2: 3.5, carrier: 8.0, load: 25.0, load_com: 0.10, load_inertia: 1.2, wheel_inertia: 0.46, gravity: 9.81}

controller:                  # required
  # name (required): which law runs: iftstsmc | ftstsmc | ftstsmc1 | ftsmc | pd.
  # The gain sets below are the keyword arguments of make_controller (docs/CONTROL.md "Parameters");
  # each gain is a scalar or per joint. A gain set or gain left out (or null) takes the law's
  # default, which is the paper's value shown here. Rules (docs/CONTROL.md "Parameters"): every k,
  # c, lam, eta, ks, kp, kd, eps, gamma (adaptation), w_max, width > 0; rho, leakage >= 0; alpha and
  # ftsmc's gamma in (0, 1); ftstsmc beta > 1; iftstsmc beta >= 1; w_law paper | uniform.
  name: iftstsmc
  # ftsmc: lam (λ), gamma (γ, the exponent), eta (η, switching gain), ks (k_s), eps (|e| floor, joint units)
  ftsmc:    {lam: 1.0, gamma: 0.66, eta: 2.0, ks: 10.0, eps: 1.0e-4}
  # ftstsmc: k1..k4 (super-twisting gains), rho (ρ, switching gain), alpha, beta (surface
  # exponents), eps (|e| floor, joint units), w_law (paper: sig^½/sig^{3/2}; uniform: sign/sig²)
  ftstsmc:  {k1: 1.80, k2: 1.90, k3: 18.70, k4: 6.40, rho: 2.00, alpha: 0.66, beta: 2.00, eps: 1.0e-4, w_law: paper}
  # ftstsmc1: c (linear surface slope, 1/s), k1..k4 as ftstsmc
  ftstsmc1: {c: 5.0, k1: 1.80, k2: 1.90, k3: 18.70, k4: 6.40}
  iftstsmc:
    k1: 3.00            # default 3.00
    k2: 2.30            # default 2.30
    k3: 56.69           # default 56.69
    k4: 229.54          # default 229.54
    alpha: 0.52         # in (0, 1); default 0.52
    beta: 1.01          # > 1; default 1.01
    eps: 1.0e-4         # joint units, floor of |e| in |e|^(α−1); default 1e-4
    w_law: paper        # paper | uniform; default paper
    # use_bias and gamma are tuned, not the paper's (it gives no RBF settings): found with
    # `umac-ctrl simulate` on the untouched reference plant, full 26-s cycle at κ = 1 and
    # κ = 10, over use_bias × γ ∈ 500…20000 × width ∈ 0.5…3. With the nominal bias
    # compensated the network only learns D, which lowers RMSE on every joint. γ = 1000 is
    # the largest γ whose loop stays regular: from γ ≈ 2000 the 1-ms adaptive loop chatters,
    # MASSE then moves by 1–3 % under a 1e-12 m change of the initial state (and under
    # step halving), and from γ ≈ 5000 (or width ≥ 2) the late-cycle error grows.
    use_bias: true      # false: the RBF learns F = f + D; true: the RBF learns D only; default false
    adapt: gradient     # gradient | paper; default gradient
    gamma: 1000.0       # adaptation gain γ (unused for adapt: paper); default 500
    leakage: 0.0        # σ-modification, >= 0; default 0
    w_max: 1.0e4        # projection bound on ‖Ŵ_i‖; default 1e4
    width: 1.0          # Gaussian width b; default 1
    # centres: (m, 2) node centres in the scaled input space; null = (ξ, ξ), ξ ∈ {−1, −½, 0, ½, 1}
    centres: null
    # q_center / q_span / v_span: RBF input scaling per joint (joint units, joint units/s; spans
    # > 0); null = from machine.joints (centre and half-range of limits, max_velocity)
    q_center: null
    q_span: null
    v_span: null
    w0: null            # initial weights, one row of m (one per centre) per joint; null = zeros
  # pd: kp (1/s²), kd (1/s)
  pd: {kp: 100.0, kd: 20.0}

trajectory:                  # required
  # kind (required): electrocoating (the 26-s cycle of docs/PLANT.md; needs the six joints above) |
  # csv (csv_path: time + one column per joint)
  kind: electrocoating
  csv_path: null             # csv file, relative to this config file; default null
  # Initial tracking error per joint (joint units), |e0| <= safety.max_initial_error; default 0.
  initial_error: [0.005, 0.005, 0.02]
  # Metric windows (docs/CONTROL.md "Metrics"): MASSE over t >= t_ss (s, >= 0; default 3.0), and a
  # second MASSE leaving out tank_window (s, [start, end]; default [3.8, 6.0]).
  t_ss: 3.0
  tank_window: [3.8, 6.0]
  # Convergence time: first t after which |e| stays below this (per joint, > 0, joint units);
  # default [1e-3, 1e-3, 5e-3].
  convergence_threshold: [1.0e-3, 1.0e-3, 5.0e-3]

loop:                        # required
  rate_hz: 1000.0       # Hz, (0, 10000]: control rate; lower it for links whose round trip exceeds the period; default 1000
  spin_us: 50           # µs, < period: busy-wait this long before each deadline after sleeping; default 200 (50 here: the emulator shares the loop's CPU, and its servo ticks cannot run while the loop spins)
  realtime:             # default: every key's default
    sched_fifo: false   # SCHED_FIFO when permitted (root or CAP_SYS_NICE); warned when refused; default false
    priority: 80        # 1..99; default 80
    cpu: auto           # the loop's CPU (int), auto = the last of 2 or more (none with SCHED_FIFO), null = none; the log writer kept off it, the emulator beside it; default auto
    mlockall: false     # lock memory to avoid page faults; default false
    gc_freeze: true     # gc.freeze() + gc.disable() after start-up; default true
    timer_slack_ns: 1   # ns, >= 1: PR_SET_TIMERSLACK for the loop thread; null = leave as is; default 1
    slice_us: 100       # us, 100..100000: the loop thread's EEVDF time slice (Linux >= 6.12, no privileges needed); null = leave as is; default 100
    cpu_latency_us: 0   # us: the CPU wake-up latency requested of PM QoS (/dev/cpu_dma_latency) while the loop runs; 0 = idle CPUs poll, never halt (a halted VM CPU wakes late); needs write access to the device (root); null = leave as is; default 0

transport:                   # required
  # url (required): tcp://host:port | udp://host:port | serial:///dev/ttyX?baud=38400 (baud: one
  # of the PMAC's I54 rates, default 38400) | sim:// (in-process emulator).
  # For dry-run, port 0 means "the port the started emulator picked".
  url: udp://127.0.0.1:0
  target: emulator      # required: emulator | umac: run refuses an emulator, dry-run refuses a umac
  timeout_ms: 20.0      # ms per request, > 0; default 20
  retries: 1            # retries of idempotent reads (UDP only), 0..10; default 1

safety:                      # required
  following_error_limit: [0.02, 0.02, 0.2]   # required, per joint, > 0: |e| above this aborts
  max_initial_error: [0.02, 0.02, 0.1]       # required, per joint, > 0: start-up refuses larger errors
  max_comm_failures: 5                       # consecutive failed exchanges before abort, >= 1; default 5
  heartbeat_var: 1000                        # P-variable (0..8191) the loop advances every cycle; default 1000
  heartbeat_echo_var: 1001                   # P-variable the watchdog PLC copies it into, != heartbeat_var; default 1001
  heartbeat_echo_max_lag: 100                # cycles the echo may lag before abort, >= 1; default 100
  watchdog_timeout_ms: 50                    # ms: the PLC kills the motors after this long without heartbeat; default 50
  watchdog_plc: 1                            # PLC number (1..31) of firmware_programs/watchdog.pmc; default 1
  download_watchdog: true                    # download + enable the watchdog PLC at start-up; default true

logging:                     # required
  enabled: true         # write an MCAP run log; default true
  dir: runs             # default --log is runs/<timestamp>-<controller>.mcap (relative to the working directory); default runs
  queue_size: 8192      # samples buffered between loop and writer process, >= 16; overflow is counted; default 8192
  flush_interval_s: 0.5 # s, (0, 1]: writer flushes at least this often (a crash loses at most this); default 0.5
  chunk_size: 1048576   # bytes per MCAP chunk (zstd), >= 1024; default 1048576

plant:                       # required for target emulator; optional (unused) for target umac
  # The reference plant of docs/PLANT.md "Uncertainties" (emulator and simulate only). Vary it for
  # robustness studies; never tune it to favour a controller. Keys are required unless a default is
  # given.
  seed: 0                       # integer >= 0: seeds every random process (noise) of a run
  uncertainty_scale: 1.0        # κ >= 0: multiplies friction, external disturbance and bath forces
  # Left/right connecting rod: k_lin N/m, c_lin N·s/m between the P points; k_rot N·m/rad,
  # c_rot N·m·s/rad between the θ; all >= 0.
  coupling: {k_lin: 5.0e4, c_lin: 1.0e3, k_rot: 1.0e4, c_rot: 100.0}
  # Viscous + smooth Coulomb friction, tanh(v/v_s): sliders N·s/m, N, m/s; wheels N·m·s/rad,
  # N·m, rad/s; all >= 0, *_vs > 0.
  friction: {slider_viscous: 80.0, slider_coulomb: 30.0, slider_vs: 0.005, wheel_viscous: 0.1, wheel_coulomb: 0.3, wheel_vs: 0.01}
  disturbance:
    slider_amp: [10.0, 5.0]      # N, >= 0, one per slider_freq
    slider_freq: [2.0, 7.3]      # rad/s, >= 0, as many as slider_amp
    slider2_phase: 1.0           # rad, phase shift of slider 2's disturbance
    wheel_amp: 0.2               # N·m, >= 0
    wheel_freq: 3.0              # rad/s, >= 0
    noise_std: 0.0               # N or N·m, >= 0: band-limited noise on every joint, seeded; default 0
    noise_bandwidth_hz: 5.0      # Hz, > 0: bandwidth of that noise; default 5
  # Electro-coating bath: surface_z m (bath surface height of P), width > 0 m (logistic
  # immersion width), buoyancy N, density kg/m³, drag_area m², slam N, slam_tau > 0 s,
  # rot_drag_quad N·m·s²/rad², rot_drag_lin N·m·s/rad; forces >= 0.
  bath: {surface_z: -0.88, width: 0.02, buoyancy: 40.0, density: 1050.0, drag_area: 0.3, slam: 150.0, slam_tau: 0.15, rot_drag_quad: 1.0, rot_drag_lin: 0.5}
  # True plant vs machine.masses, relative (> -1): 0.05 = the true load is 5 % heavier.
  model_error: {load: 0.05, link1: 0.10, link2: -0.10, inertia: 0.10}
  # screw_efficiency in (0, 1]; dac_bits 2..32: resolution of the ±100 % drive output.
  drives: {screw_efficiency: 0.9, dac_bits: 16}
  encoders: {bits: 22}          # encoder resolution, 1..32 bits per motor turn
  servo_hz: 2258.6              # Hz, 100..20000: emulator servo clock (I10 follows from it)
  command_latency_us: 0.0       # µs, >= 0: emulator: extra delay before a reply; default 0
  command_jitter_us: 0.0        # µs, >= 0: emulator: jitter of that delay; default 0
  # What makes the two sides differ (see the header, and config/emulator.yaml for the rules).
  asymmetry:
    com_offset: 0.05            # m, + towards the left side: left half car body ×1.05, right ×0.95
    rod_length: 2.0             # m between the two sides' P points
    friction_scale: [1.0, 1.1]  # per side [left, right]
    drive_gain: [1.0, 0.9]      # per side [left, right]
    disturbance_phase: [0.0, 1.5707963267948966]  # rad, per side: the right side a quarter period ahead
    noise_streams: per_side     # each side's noise from its own stream (matters only with noise_std > 0)
