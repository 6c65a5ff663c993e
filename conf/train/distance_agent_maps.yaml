# G_D on the maps the agent builds (`nrns data agent-maps`), fine-tuned from a G_D trained on
# videos (conf/train/distance.yaml): the same network, its weights the start
# (model.init_args.init_from), validated on maps of held-out scenes (val/rank_acc there is
# the rank accuracy on the agent's own frontiers).
seed_everything: 0
trainer:
  default_root_dir: runs/train/distance_agent_maps
  accelerator: auto
  devices: 1
  strategy: auto
  max_epochs: 6
  log_every_n_steps: 10
model:
  class_path: nrns.models.distance.DistanceModule
  init_args:
    lr: 1.0e-4
    weight_decay: 0.0
    init_from: runs/train/distance/checkpoints/network.pt
    network:
      class_path: nrns.models.distance.DistanceNetwork
      init_args:
        feature_dim: 512
        hidden_dim: 512
        dropout: 0.6
        conv: transformer
        distance_cap: 7.5
data:
  class_path: nrns.data.datamodules.AgentMapData
  init_args:
    train_maps: runs/data/agent_maps_train
    val_maps: runs/data/agent_maps_val
    batch_size: 32
    seed: 0
