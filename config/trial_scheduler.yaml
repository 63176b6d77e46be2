# trial_scheduler parameters (ros__parameters format).
#   ros2 run pegimp_ros trial_scheduler --ros-args --params-file config/trial_scheduler.yaml \
#     -p output_dir:=/data/campaigns/square-paper
/**:
  ros__parameters:
    campaign_id: square-paper
    pegs: [square]          # triangle square hexagon cylinder, run in this order
    design: paper           # paper | uniform | file | suggested | adaptive
    seed: 0
    count: 0                # paper: random subset of the 6561 rows (0 = all); uniform/suggested: sets per peg
    repeats: 1
    trial_timeout_s: 60.0
    max_retries: 2          # retries of a trial that aborted on the robot; then it is left for a resumed run
    output_dir: ""          # required: campaign.yaml, trials.csv, results.csv go here
    cells: [""]             # namespaces of the bridges, e.g. ["/cell1", "/cell2"]; "" = own namespace
    design_file: ""         # CSV, YAML or authors' txt for design: file
    min_probability: 0.5    # design: suggested
    limit: 0                # stop after this many trials in this run (0 = no limit)
    status_period_s: 1.0
    command_subscribers: 1  # 2 when a recorder should see every command
    result_subscribers: 1   # this scheduler; 2 when a recorder should see every result
    confirm_recording: false  # true: a trial counts once the recorder has its result on disk
    viewers: 0              # viewer nodes (live view) the first command waits for; 1 with --live
    max_outage_s: 0.0       # end the run when every cell has failed this long (0 = wait)
    cell_addresses: [""]    # robot host:port of each cell, for log lines
    discovery_timeout_s: 10.0
    service_timeout_s: 10.0
    # design: adaptive (docs/adaptive.md); at least one of target_successes and budget
    target_successes: 0     # stop a peg at this many verified successes (0 = no target)
    budget: 0               # at most this many trials per peg (0 = no budget)
    batch: 0                # sets per model update (0 = one per idle cell)
    pool: ""                # "paper", "uniform", "replay" (with replay_data), a design file, or "" (free proposals)
    pool_size: 0            # sets of pool "uniform" (0 = 6561)
    prior: ""               # feasibility model directory used as the prior
    allow_prior_on_target: false  # use a prior whose card says it knows a campaign peg
    goal: successes         # successes | map
    replay_data: ""         # the replay data of pool "replay"
    remote_cells: false     # true: the bridges run on other PCs (pegimp campaign --remote-cells)
    clock_skew_warn_s: 0.5  # remote cells: warn when a cell's clock is off by more than this
