# The paper's full sizes, for a GPU machine: `make run-paper` runs `dvc exp run` with every value
# below set on top of params.yaml (`pasture profile paper` prints the -S arguments). Kept from the
# default profile on purpose: validation years for early stopping (never the test years), training
# statistics only, and the crop-ensemble conditioning (set sequences.condition: none and
# climatology_anchor: false for the heights-only input of the paper).
synthesize:
  grid: {rows: 100, cols: 100, extent_x_m: 10.0, extent_y_m: 10.0}   # the paper's 0.1 m cells
train:
  loop:
    crop: 32                      # the paper's 32 x 32 tiles
    max_epochs: 40
    patience: 10
    batch_size: 256               # paper: 3072 tiles on 8 GPUs
    batches_per_epoch: 200
    validation_batches: 32
    learning_rate: 0.001
    threads: 8
  convlstm_unet:
    channels: [32, 64, 128]
    encoder_layers: 2
    decoder_layers: 2
    dropout: 0.4
    loop: {}                      # no per-model shortening
  simvp:
    hidden: 256
    blocks: 8
    dropout: 0.4
    loop: {}                      # no per-model shortening
evaluate:
  mc_samples: 500
  mc_chunk: 50
  forecast_every_days: 1          # every test day, as the paper
  tiling: {tile: 32, stride: 16, pad: 16}
  calibration: {level: 0.9, forecast_every_days: 2, max_pixels: 1000000}
  workers: 8                      # of the GPU machine's 16 cores
perceive:
  prediction: {mc_samples: 500, mc_chunk: 50}
lidar:
  sensor: {horizontal_beams: 512} # the authors' 512 x 8 beams
plan:
  model: convlstm_unet            # the paper's network plans
  trials: 50
  mc_samples: 500
gp:
  comparison:
    trials: 50                    # all of the plan stage's trials, as the paper
season:                           # enough seasons for 0.5 mm intervals (metrics/season.json
  seeds: [31, 32, 33, 34, 35]     # seasons_for_half_mm), every 14 days beside every 7
  schedules: [adaptive, heuristic, every_7_days, every_14_days]
  mc_samples: 6
  workers: 8
