# Default profile: the whole pipeline in minutes on 2 CPU cores. Every stage validates this file
# against adapters/params.py at start (unknown keys, wrong types and out-of-range values stop it).

weather:
  input_dir: data/raw/weather     # every .met/.MET file here is one site (site = file name)
  gap_fill: none                  # none: a missing day is an error; linear: interpolate short gaps
  max_gap_days: 0                 # longest gap that gap_fill: linear may fill
  repair: refuse                  # day-level defects (mint > maxt, negative radn or rain, a
                                  # repeated date): refuse | fill (interpolate the bad values,
                                  # keep the first row of a date) | swap (swap inverted
                                  # temperatures, fill the rest); repaired days are listed
  first_year: null                # optional year window
  last_year: null

growth:
  backend: lingra                 # lingra (pcse's LINGRA on the weather) | apsim (your APSIM output)
  management: null                # a farm's dated events, data/raw/management/<farm>.csv
                                  # (docs/your-data.md): drive LINGRA for the years the table
                                  # covers; set beside an APSIM report's harvests
  lingra:
    production_level: water_limited   # potential | water_limited | nitrogen_limited
    wind_m_s: 2.0                 # used where a weather file has no wind column
    elevation_m: 300.0
    angstrom_a: 0.18
    angstrom_b: 0.55
    co2_ppm: 360.0
    crop:                         # overrides of pasture/history/lingra_parameters.py DEFAULT_CROP:
      TempBase: 3.0               # calibrated on the FAO grassland experiments (validate_growth,
      LUEmax: 3.6                 # site-held-out; docs/growth-validation.md)
      LUEreductionSoilTempTB: [-20.0, 0.0, 3.0, 0.0, 8.0, 1.0, 40.0, 1.0]
    soil: {}                      # overrides of DEFAULT_SOIL (fine-loamy Iowa Mollisol)
    site: {}                      # overrides of DEFAULT_SITE
    mowing:                       # cut green leaf to the residual on these days (MM-DD) each year
      dates: ["05-15", "06-15", "07-15", "08-15", "09-30"]
      residual_kg_ha: 650.0       # calibrated as the crop values (about 36 mm with agpasture; LINGRA's
                                  # generic 1700 is LAI 4.25, above LAIcrit: regrowth suppressed)
    nitrogen:                     # apply_n events (nitrogen_limited only): 84 kg N/ha as the paper
      dates: ["01-01", "08-15"]
      amount_kg_ha: 84.0
      recovery: 0.7
  apsim:                          # APSIM Next Generation output: .db (Report table) or .csv export
    path: data/raw/apsim/simulation.db
    table: Report                 # a daily report ([Clock].DoReport), not a per-harvest one
    checkpoint: Current           # APSIM's latest run; name another saved checkpoint to read it
    columns:                      # AgPasture variables ([species].Name as APSIM reports them);
      date: Clock.Today           # harvested_kg_ha, lai and site may be absent from the report
      green_dm_kg_ha: AGPTallFescue.AboveGroundLiveWt
      harvested_kg_ha: AGPTallFescue.HarvestedWt
      lai: AGPTallFescue.LAITotal
      soil_water: null            # root-zone soil water (e.g. a report column of
                                  # sum([Soil].Water.MM)): weights the crop ensemble's members
      site: SimulationName

validate_growth:                  # the growth model against measured growth (stage validate_growth)
  experiments: data/raw/grassland-fao/fao-lowland-grassland-59-by-site.tar.xz  # pcse experiments
  repair: swap                    # as weather.repair: these files' TMAX and TMIN are transposed
  limit: null                     # the first n experiments (null: all 59)
  workers: 2                      # experiment processes (runner: dask sends them to its cluster)
  calibration:                    # the grid the site-held-out calibration chooses among (every
    residual_kg_ha: [500.0, 650.0, 800.0]   # combination; TempBase moves the soil-temperature
    crop: {TempBase: [3.0], LUEmax: [3.2, 3.6]}  # reduction with it, 3 -> 8 degC; 4-6 lost)
  forecast:                       # accumulated biomass from each weekly observation
    members: 6                    # crop ensemble: the nearest other years of the site's weather
    leads_days: [7, 14, 28]

height:
  relation: agpasture             # agpasture (APSIM HeightfromDM) | linear (needs height.linear)
  agpasture: {h_min_mm: 25.0, h_max_mm: 600.0, mass_for_max_kg_ha: 10000.0, exponent: 2.8}
  linear: null                    # e.g. {slope_kg_ha_per_mm: 20.0, intercept_kg_ha: 0.0}
  split: {validation_years: 2, test_years: 3}   # the last years are held out
  growing_season_months: [5, 6, 7, 8, 9]
  winter_months: [12, 1, 2]

crop_ensemble:                    # the growth model run on from each origin, one member per
                                  # training year's weather
  soil_water_bandwidth: 0.5       # members weighted by how close their soil water was to the
                                  # origin's that day: kernel width in the members' spread
                                  # (null: equal weights; chosen on the validation years)

synthesize:
  seed: 20240521
  grid: {rows: 50, cols: 50, extent_x_m: 10.0, extent_y_m: 10.0}     # rows run along x; 0.2 m
                                  # cells (the paper: 100 x 100, the paper profile)
  bases:                          # the paper's seven bases (centre and length-scale in metres)
    - {centre_m: [5.0, 5.0], length_scale_m: 1.25, amplitude: 4.167, multiplier: 1.2}
    - {centre_m: [3.0, 4.0], length_scale_m: 1.25, amplitude: 4.167, multiplier: 1.8}
    - {centre_m: [2.0, 1.5], length_scale_m: 1.50, amplitude: 2.5, multiplier: 1.0}
    - {centre_m: [8.0, 8.0], length_scale_m: 1.75, amplitude: 6.667, multiplier: 1.2}
    - {centre_m: [8.0, 1.5], length_scale_m: 1.25, amplitude: 3.333, multiplier: 1.5}
    - {centre_m: [1.0, 1.0], length_scale_m: 1.25, amplitude: 3.333, multiplier: 1.1}
    - {centre_m: [1.0, 9.0], length_scale_m: 2.50, amplitude: 4.167, multiplier: 1.4}
  weights: {variance: 2.0, length_scale_days: 22.0}   # squared-exponential GP of each weight
  pixel_noise: {mean_mm: 5.0, std_mm: 3.0}
  chunk_days: 64                  # days computed at a time (memory, not results)
  example_days: ["04-01", "06-15", "08-01", "10-15"]   # plotted from the last year

sequences:                        # shared by train and evaluate
  alpha: 15                       # input frames = predicted frames (paper 15)
  deltas: [1, 4]                  # strides in days (paper 1 and 4); one train stage per delta
  condition: crop_ensemble        # every model's conditioning (train.<model>.condition may
                                  # choose its own): climatology adds the training years'
                                  # day-of-year mean height as a channel; crop_ensemble also
                                  # gives each predicted frame the crop-model ensemble's forecast
                                  # from the last input map (mean and spread); none: heights
                                  # only, as the paper

train:
  models: [convlstm_unet, simvp]  # one train stage per model and delta
  loop:                           # shared by the models; each may override in its own `loop`
    seed: 7
    crop: 16                      # training window side in px (paper tiles: 32)
    max_epochs: 40
    patience: 10                  # early stopping on the validation years (paper 10); the
                                  # models below stop sooner where their better epochs came
                                  # closer together (plots/series/train), so the same epochs win
    batch_size: 64
    batches_per_epoch: 50
    validation_batches: 8
    learning_rate: 0.002
    weight_decay: 0.01
    gradient_clip: 1.0
    threads: 2
  convlstm_unet:                  # paper: channels [32, 64, 128], 2 + 2 layers, dropout 0.4
    channels: [8, 16, 32]
    encoder_layers: 1
    decoder_layers: 1
    dropout: 0.1
    climatology_anchor: true      # residual from the shifted-climatology forecast
    level_branch: 128             # field-level MLP beside the convolutions; 0: none (paper)
    loop: {crop: 12, batch_size: 32, max_epochs: 14, batches_per_epoch: 16,
           validation_batches: 4, patience: 2}   # 10x slower/sequence: smaller windows
                                                  # and batches; its better epochs came
                                                  # at most 2 apart (plots/series/train)
  simvp:
    patch: 4
    hidden: 64
    blocks: 4
    kernel: 5
    dropout: 0.2                  # full-field validation RMSE at delta 1 / 4: 13.22 / 21.17 mm
                                  # (0.1: 13.14 / 21.56; delta 4 overfits after 2 epochs)
    climatology_anchor: true
    level_branch: 128
    loop: {patience: 3, max_epochs: 9}   # 50 batches an epoch (25: 13.80 / 21.69 mm at
                                  # dropout 0.1); its better epochs came up to 3 apart and the
                                  # last at 8 (delta 1; delta 4 stops at 5), so 9 keeps the
                                  # winners and saves 2 epochs of 9 s (plots/series/train)

evaluate:
  mc_samples: 3                   # K stochastic passes per forecast (paper 500); the
                                  # calibration gives the MC map little weight
                                  # (metrics/evaluate.json calibration.pixel: 0 at most leads)
  mc_chunk: 3                     # passes batched together (CPU: small batches are fastest)
  forecast_every_days: 5          # a test forecast starts every n-th day (paper: every day);
                                  # 410 forecasts over 3 test years (a ConvLSTM forecast with
                                  # its K = 3 MC passes and the deterministic one: ~0.3 s on
                                  # 2 cores with 2 workers, scoring included)
  gp_every_forecasts: 18          # the GP forecasters forecast from every 18th of those origins
                                  # (an exact posterior on the field: 0.6 s product, 1.1 s
                                  # paper; 12 a kernel and stride, 4 a test year: their RMSE
                                  # is 20-45 mm against the models' 13-22, far past noise)
  tiling: null                    # null: whole field at once; {tile: 32, stride: 16, pad: 16}
  calibration:                    # fitted on validation-year forecasts
    level: 0.9
    forecast_every_days: 20
    max_pixels: 200000
    pattern_every_days: 3         # training sequences that measure each pixel's spread
                                  # against the field mean (pasture/prediction/calibration.py)
  bootstrap_draws: 1000           # intervals and paired tests (blocks of overlapping forecasts)
  map_leads: [5, 15]
  scatter_pixels: 20000
  seed: 11
  workers: 2                      # forecast processes of one torch thread each: small
                                  # convolutions use 2 cores better so (ConvLSTM MC forecasts
                                  # x1.2, deterministic x1.4 against one process of 2 threads:
                                  # bench/evaluate_workers.py)

lidar:                            # simulated flights over test-year days
  origin: "07-01"                 # last flown day (MM-DD of the test year): a forecast origin
  deltas: [4]                     # fly the alpha input days of a forecast per stride: the
                                  # paper's 15 worlds are delta 4 ([1, 4] adds 11 flights)
  plants: 25000                   # 250 per m^2 on 10 m x 10 m, as the paper
  seed: 5                         # plant positions, yaw, species and blade shapes (all days)
  gap_fraction: 0.15              # canopy gap the blade widths are calibrated to (null: as given)
  margin_m: 1.5                   # mowed ring around the plot (the ground-plane points)
  ring: bare                      # bare | mowed (short grass, ring_height_m)
  ring_height_m: 0.03
  tilt_deg: 0.0
  sensor:                         # mode paper: the authors' sensor; mode vlp16: a VLP-16 mounted
    mode: paper                   # pushbroom on a lawnmower path (channels, rotation_hz,
    horizontal_beams: 256         # azimuth_step_deg, speed_m_s, height_m, lane_spacing_m,
    vertical_beams: 8             # overshoot_m, noise_m 0.03, ranges); the paper's 512
                                  # beams across (paper profile) double the points, not the
                                  # heightmap's accuracy (~1,100 returns a 0.2 m cell at 512)
    half_fov_deg: 15.0
    grid_spacing_m: 0.3
    height_m: 2.0
    noise_m: 0.004                # range noise sigma (paper: 4 mm)
    min_range_m: 0.9
    max_range_m: 100.0
    drop_probability: 0.0
    trajectory_sigma_m: 0.0       # what a field flight adds (all 0: the paper's ideal sensor;
    attitude_sigma_deg: 0.0       # mode vlp16 defaults to a field flight: 3 cm range noise,
    drift_length_m: 60.0          # 2 cm and 0.1 deg of GNSS/INS error decorrelating over 60 m
    wind_sway_m: 0.0              # of path, 2 cm of wind sway, second returns from 30% of
    second_return_share: 0.0      # canopy hits)
  format: laz                     # laz | las | ply
  workers: 2                      # flights simulated at once (a plain process pool; each
                                  # builds and casts its own mesh on one core)

perceive:                         # every LAS/LAZ/PLY in input_dir; your own flights too
  input_dir: data/lidar
  plot:                           # where the plot lies in the clouds' coordinates
    origin_m: [0.0, 0.0]          # the plot corner (x, y in the clouds' CRS, metres)
    rotation_deg: 0.0             # the plot's x axis (map rows), counter-clockwise from east
    outline: null                 # or a GeoJSON file: the plot's rectangle, corners counter-
                                  # clockwise from the origin (replaces origin_m, rotation_deg)
    crs: null                     # the clouds' CRS where their files carry none (EPSG:32615)
  max_points: 50000000            # refuse larger clouds (thin or tile them)
  read_timeout_s: 300.0           # a file that takes longer to read is refused (a worker
                                  # process reads each file, so a crash in it is an error too)
  grid: null                      # the paddock's grid: null is the synthesised field's; or
                                  # {cell_m: 0.25, extent_m: [40.0, 25.0]} (x along map rows;
                                  # extent_m null takes the sides of plot.outline)
  quality:                        # per-flight gates, reported in metrics/perception.json; a
                                  # flight failing one is refused, or kept and marked (flag)
    max_tilt_deg: 10.0            # ground tilt
    min_perimeter_points: 100     # points in the margin around the plot (the ground noise and
                                  # the plane fits read them)
    min_perimeter_spread: 0.5     # perimeter's smallest principal spread / the plot's
    min_kept_share: 0.02          # plot points kept after the ground cut
    max_bare_share: 0.5           # map cells read as bare ground
    min_occupied_share: 0.3       # map cells with returns before filling
    max_gap_m: 1.0                # widest patch without returns that is filled
    max_ground_residual_mm: 50.0  # robust std (MAD) of perimeter heights about the ground
                                  # (a VLP-16's 3 cm range noise gives about 31)
  on_bad_flight: refuse           # refuse (exit 2 naming the flight) | flag (keep it, marked;
                                  # a cloud that gives no map at all is skipped and listed)
  statistics: [max_denoised, max, 99.5, 99.0, 95.0]   # per-cell statistic of point heights:
                                  # the first for flights of unknown truth, else the best
  fit: cloth                      # cloth (CSF, any terrain) | least_squares (paper; flat plots)
                                  # | orthogonal | ransac (planes on the perimeter)
  cloth:                          # the cloth simulation filter's settings
    resolution_m: 0.2             # cloth particle spacing (0.1 sags into a canopy of 500
                                  # points per m^2 between its ground returns)
    rigidness: 2                  # 1 steep, 2 rolling, 3 flat terrain
    class_threshold_m: 0.03       # points this close to the cloth are ground
    iterations: 500
    node_m: 0.25                  # spacing of the fitted ground surface's nodes
    thinning_m: 0.05              # the cloth rests on the lowest point of each square
  crop_margin_m: 1.0              # perimeter band outside the plot cropped with it
  ground_sigmas: 2.0              # drop plot points within this many ground-noise sigmas
                                  # (robust std of the perimeter) of the ground
  bare_sigmas: 1.0                # a cell is bare when its highest return is less than this
                                  # many ground-noise sigmas above the highest the noise alone
                                  # reaches over its returns
  max_las_scale_m: 0.001          # refuse LAS files quantised coarser than this
  percentiles: [50.0, 75.0, 90.0, 95.0, 99.0, 99.5, 99.9]
  growth_deltas: [4, 8]           # growth between flights this many days apart
  prediction:                     # the trained models fed the flights' heightmaps
    mc_samples: 10
    mc_chunk: 4
    seed: 13

plan:                             # Monte Carlo trials of deployment policies (the paper's set-up)
  model: simvp                    # trained model whose MC-dropout forecast is planned on
  delta: 1                        # its stride; the horizon is its alpha frames
  trials: 20                      # the paper: 50 (paper profile)
  seed: 21
  mc_samples: 10
  policies: [intermittent, intermittent_submodular, heuristic, random, lawnmower]
  budget:
    days: [5, 12]                 # l ~ U{5..12}
    per_day: [4, 9, 16, 25, 36, 49, 64]   # l_t; robots = l_t * l
  robots: {noise_mm: [2.0, 8.0], cost: [0.5, 1.5]}   # uniform ranges per robot
  paper:                          # the paper's objective (intermittent)
    w1: [5.0, 10.0]               # waiting penalty weights, one set of trials each
    w2: 0.1
    w3: 1.0
    distance_floor_m: 0.1         # co-located picks are this far apart, not log 0
    variance_scale_mm: 10.0       # variances in cm^2 in the objective
  variance_reduction:             # intermittent_submodular; footprint and tau as the update model
    footprint_m: 1.0
    tau_days: 3.0
    reference_mm: 10.0            # robot quality q = s^2 / (s^2 + noise^2) at this spread s
    emphasis_days: 3.0            # weight days towards the horizon end (null: all days alike)
  update:                         # measurements -> corrected forecast -> 10 more steps
    footprint_cells: 1
    length_m: 6.0                 # the kriging of a horizon's residual (its correlation
    tau_days: 6.0                 # length and time, its field-level share): chosen on the
    level_share: 0.0              # validation years' trials (docs/planning.md)
    leads: 10
  budget_curve: {per_day: 16, days: [2, 4, 6, 8, 10, 12], instances: 5}
  workers: 2                      # trial processes (a plain process pool; 1: in the stage)

gp:                               # the paper's second comparison: a Gaussian process forecaster
                                  # and mutual-information placement, exact on the full grid
  kernels:                        # each fitted per delta (gp_fit), scored as gp_<name> (evaluate)
    paper: {}                     # SE(x, y) + linear(t) + noise, as the paper
    product: {spatial: squared_exponential, temporal: matern32}   # separable space x time
  prior: climatology              # climatology: the historical day-of-year mean (paper) |
                                  # shifted_climatology: the last map moved by its change
  points: 1000                    # training pixels drawn across the alpha input maps (paper 1,000)
  fit:                            # hyperparameters maximise the summed exact marginal likelihood
    forecasts: 2                  # of this many validation-year windows (one pixel draw each)
    max_iterations: 200           # L-BFGS-B; not converging is reported in metrics/gp_fit.json
    seed: 3
  comparison:                     # forecaster {dl, gp} x placement, each updated by its own
    kernel: product               # forecaster's rule, on the plan stage's trial instances
    trials: 10                    # the first n of plan's trials (same budgets, teams, truth;
                                  # one per worker; the paper profile: all 50)
    placements: [intermittent, intermittent_submodular, mutual_information, heuristic]
    example_trial: 0              # its plans and maps are drawn
    workers: 2                    # trial processes
    dense_check:                  # the paper's 10 x 10 reduction: structured MI gains against
      side: 10                    # the dense covariance's (metrics/gp.json mi), before the
      per_day: 8                  # first pick and after a plan of per_day x days picks, at
      days: 8                     # this many random cells
      locations: 50

season:                           # the closed-loop season (stage `season`): schedules compared
  model: simvp                    # on every test year's season of the synthesised field
  delta: 1                        # the stride that forecasts each day
  start: "05-01"                  # first and last day (MM-DD) of each test year
  end: "09-30"
  per_day: 16                     # picks on a deployment day (fixed schedules: the 4 x 4 lattice)
  budget_days: null               # deployment days of adaptive and heuristic (null: as many
                                  # as every_7_days flies)
  schedules: [adaptive, heuristic, every_7_days]   # also every_14_days (14 phases: 14 more
                                  # fields a day; the paper profile plays it)
  policy: intermittent_submodular # adaptive's planner over each horizon
  robot_noise_mm: 4.0             # each robot's measurement noise
  mc_samples: 3                   # MC dropout passes of each day's forecast (all schedules
  mc_chunk: 1                     # and phases in one batch), this many passes at a time
                                  # (SimVP, one thread: ~8 ms a field and pass)
  kriging:                        # a flight's lattice into the day's map: half the residual
    length_m: 1.0                 # one level over the field, the rest local (a long reach,
    tau_days: 3.0                 # as plan.update's, blurs the 16-pick map: every 7 days
    level_share: 0.5              # 8.29 -> 8.87 mm)
  lidar_flights: 2                # adaptive's first flights: a simulated LiDAR flight over the
                                  # true field (lidar params), perceived as `perceive` does
  triggers: []                    # adaptive's extra flights (pasture.registry.TRIGGERS):
                                  # innovation (the day after a flight whose innovation passed
                                  # its 95% bound), management (the day after a recorded cut or
                                  # grazing), growth (the crop ensemble's forecast growth since
                                  # the last flight passed growth_trigger_mm); none, each alone
                                  # and all are played beside it (measured: each costs more
                                  # than it buys, docs/monitoring.md)
  growth_trigger_mm: 30.0         # ~ the validation seasons' 70th percentile of 7 days' growth
  management_dates: null          # the farm's cuts or grazings, MM-DD each year (null: the
                                  # growth model's mowing dates, growth.lingra.mowing)
  oracle_max_gap_days: 14         # the hindsight oracle's flights are at most this far apart
  seeds: [31]                     # one season per test year (and site) and seed: a seed
                                  # draws the dropout masks, the robots' noise and the
                                  # policy's choices, not the weather (docs/monitoring.md)
  workers: 2                      # seasons played at once, one process of one thread each

flight:                           # how a robot flies a day's picks (`pasture plan --out` writes
                                  # a tour and ground-station missions per robot and day)
  router: pyvrp                   # pyvrp | ortools | nearest_neighbour | exact (<= 8 picks);
                                  # pyvrp: as short, 5x faster (bench/routing.py)
  fallback: nearest_neighbour     # flies a tour the router fails on (not installed, no
                                  # tour found), marked in tours.json; null: an error
  speed_m_s: 3.0
  hover_s: 5.0                    # over each pick, measuring
  battery_s: 900.0                # flight time with the reserve taken off; picks that do not
                                  # fit are dropped, lowest gain first, and listed
  height_m: 3.0                   # above the launch point
  launch_m: [-2.0, -2.0]          # plot metres (outside the plot corner)
  launch_points: null             # or a GeoJSON file of launch Points on the map (WGS 84):
                                  # one for every robot, and/or Points with a `robot` property
                                  # for robots launched elsewhere (a field with a CRS only)

monitor:                          # the monitoring flow (`pasture monitor run | serve`)
  folder: data/monitor            # <folder>/<pasture>/: inbox/ (drop flights here), state.sqlite,
                                  # archive/, quarantine/, missions/<date>/
  delta: 1                        # stride of the registered model that forecasts
  alias: champion                 # registry alias of that model (models:/pasture-*-delta1@alias)
  season: {start: "05-01", end: "09-30"}   # flights outside count against no budget
  budget: {days: 20, per_day: 16} # deployment days over the season; picks a day
  policy: intermittent_submodular
  robot_noise_mm: 4.0             # the team's measurement noise
  robots: 4                       # team size: each flies a tour of per_day / robots picks a
                                  # day (null: per_day robots, one pick each); airframes and
                                  # launch from the flight section
  flight_noise_mm: 5.0            # error of a perceived map (metrics/perception.json: ~4-6 mm)
  statistic: 99.5                 # per-cell statistic of a flight's heightmap (perceive.statistics)
  mc_samples: 10
  seed: 17

runner:                           # where fan-out work runs (plan and gp trials, evaluate's
                                  # forecasts); results are identical on every runner, so no
                                  # stage declares it and changing it reruns nothing
  kind: local                     # local: each stage's process pool (plan.workers, ...);
                                  # dask: a Dask cluster (README: Running on a Dask cluster)
  address: null                   # dask: a running scheduler, tcp://host:8786; null: a
                                  # LocalCluster started by each stage on this machine
  workers: 2                      # that LocalCluster's worker processes
  threads_per_worker: 1           # tasks at once in each worker (each trial uses one thread)

tracking:
  experiment: pasture             # MLflow experiment of the stages that log runs
