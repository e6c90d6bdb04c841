# Parameters of the three EHPF nodes for `ros2 launch ehpf_ros ehpf.launch.py` (the launch file
# sets `world` and `use_sim_time` itself). Every node's full table, with units and limits, is in
# README.md; test/test_params_file.py checks that each key here is a parameter of its node.

# Shared by the planner and the optimiser: the clearance model (they must agree: a route the
# optimiser publishes is checked by the planner with the same margins) and how both take scans.
/**:
  ros__parameters:
    hard_margin_m: 0.06           # [m] beyond the robot radius: no route comes closer
    check_margin_m: 0.05          # [m] every route published or followed is checked at it
    # [m] range noise of the scans, smoothed before planner and map use them (the simulator's
    # own range_noise_std_m adds noise); negative: read from each scan, 0: none
    scan_noise_std_m: -1.0
simulator:
  ros__parameters:
    physics_rate_hz: 100.0        # [Hz]
    scan_rate_hz: 10.0            # [Hz]
    real_time_factor: 1.0         # 1.0 = real time; larger runs faster
    range_noise_std_m: 0.0        # [m]
    dropout_probability: 0.0
    max_linear_speed_mps: 0.5     # [m/s]
    max_angular_speed_radps: 2.0  # [rad/s]
    cmd_timeout_s: 0.5            # [s] of simulated time
    lockstep: false               # the experiment turns it on
    seed: 0

planner:
  ros__parameters:
    attempts: 3
    goal_tolerance_m: 0.1         # [m]
    max_linear_speed_mps: 0.5     # [m/s]
    max_angular_speed_radps: 1.5  # [rad/s]
    mode: explore                 # as the optimiser's (the launch file sets both)
    explore_budget: 0.25          # a bet may cost 25 % more than the best proven length
    wall_margin_m: 0.1            # [m] beyond the robot radius, kept by local fields
    ga_population: 50             # the paper's
    ga_crossover: 0.7             # the paper's
    ga_mutation: 0.001            # the paper's
    ga_generations: 20
    seed: 0

optimiser:
  ros__parameters:
    mode: explore                 # explore (default) | conservative (the paper's)
    memory_file: ''               # '' = ~/.ros/ehpf_ros/optimiser_<world>_<mode>.json
    ga_population: 50
    ga_crossover: 0.7
    ga_mutation: 0.001
    ga_generations: 40
    seed: 0
