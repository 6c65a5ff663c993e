# The BC w/ ResNet + GRU baseline of the paper: clone the passive videos' own actions,
# conditioned on the goal frame (the end of each sampled segment, where the action is STOP).
# Frozen ResNet18 features (cached per dataset and encoder), GRU 512, Adam 1e-4.
seed_everything: 0
trainer:
  default_root_dir: runs/train/bc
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
      class_path: nrns.models.behavior.BehaviorCloningNetwork
      init_args:
        feature_dim: 512
        hidden_dim: 512
data:
  class_path: nrns.data.datamodules.BehaviorData
  init_args:
    train_dataset: runs/data/apartment_videos
    val_dataset: runs/data/apartment_videos_val
    sequences_per_video: 50
    max_length: 40
    batch_size: 32
    seed: 0
