# Self-supervised encoder pretraining on passive frames: pose-contrastive InfoNCE (frames of a
# video within 0.5 m and 20 degrees are positives). Exports checkpoints/network.pt, a
# ResNetEncoder (a ResNet18 trunk) for `--encoder.checkpoint`. Input resolution is small so that
# CPU runs stay fast; raise it on a GPU.
seed_everything: 0
trainer:
  default_root_dir: runs/train/encoder
  accelerator: auto
  devices: 1
  strategy: auto
  max_epochs: 5
  log_every_n_steps: 10
model:
  class_path: nrns.models.pretrain.ContrastivePretraining
  init_args:
    projection_dim: 128
    temperature: 0.1
    lr: 3.0e-4
    negative_distance: 2.0     # other pairs of the same video nearer than this and
    negative_heading_deg: 45.0 # less turned are the same place, not negatives
    network:
      class_path: nrns.models.encoder.ResNetEncoder
      init_args:
        input_height: 48
        input_width: 64
data:
  class_path: nrns.data.datamodules.FramePairData
  init_args:
    train_dataset: runs/data/apartment_videos
    val_dataset: runs/data/apartment_videos_val
    pairs_per_video: 20
    max_distance: 0.5
    max_heading_deg: 20.0
    batches: mixed      # across scenes; scene draws each batch within one scene (not measured yet)
    batch_size: 64
    seed: 0
