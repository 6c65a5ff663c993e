# G_D, the distance network: two graph layers (edge_dim 16), dropout 0.6, MLP 1024-256-1,
# MSE on frontier nodes, Adam 1e-4, as in the paper, but with transformer layers, whose
# messages carry the edge's pose (`conv: gat` is the paper's; docs/results.md compares them).
# Graphs from `nrns data graphs`.
seed_everything: 0
trainer:
  default_root_dir: runs/train/distance
  accelerator: auto
  devices: 1
  strategy: auto
  max_epochs: 20
  log_every_n_steps: 10
model:
  class_path: nrns.models.distance.DistanceModule
  init_args:
    lr: 1.0e-4
    weight_decay: 0.0
    network:
      class_path: nrns.models.distance.DistanceNetwork
      init_args:
        feature_dim: 512
        hidden_dim: 512
        dropout: 0.6
        conv: transformer
        distance_cap: 7.5   # 30 forward steps of 0.25 m; saved in network.pt for the agent
data:
  class_path: nrns.data.datamodules.DistanceData
  init_args:
    train_graphs: runs/data/apartment_videos/graphs/random-0-96x128
    val_graphs: runs/data/apartment_videos_val/graphs/random-0-96x128
    samples_per_scene: 1000
    batch_size: 32
    seed: 0
