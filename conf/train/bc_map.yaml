# The BC w/ ResNet + Metric Map baseline of the paper: clone the passive videos' own actions
# from the current and goal features and the metric map of the last depth images (the map the
# agent builds: nrns/agent/metric_map.py), encoded by a linear layer, through an MLP; no GRU.
seed_everything: 0
trainer:
  default_root_dir: runs/train/bc_map
  accelerator: auto
  devices: 1
  strategy: auto
  max_epochs: 20
  log_every_n_steps: 10
model:
  class_path: nrns.models.behavior.BehaviorCloningModule
  init_args:
    lr: 1.0e-4
    network:
      class_path: nrns.models.behavior.MetricMapBCNetwork
      init_args:
        feature_dim: 512
        hidden_dim: 512
        map_dim: 256
        metric_map: &metric_map   # the data's maps must be these (checked when the fit starts)
          size: 32
          cell_size: 0.2
          window: 40
          pixel_stride: 4
          min_height: 0.2
          max_height: 1.5
data:
  class_path: nrns.data.datamodules.BehaviorData
  init_args:
    train_dataset: runs/data/apartment_videos
    val_dataset: runs/data/apartment_videos_val
    sequences_per_video: 50
    max_length: 40
    batch_size: 32
    seed: 0
    metric_map: *metric_map
