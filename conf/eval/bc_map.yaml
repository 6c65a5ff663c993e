# The BC w/ ResNet + Metric Map baseline (checkpoint from nrns train fit --config conf/train/bc_map.yaml).
world:
  building:
    family: apartment
agent:
  class_path: nrns.agent.behavior.BCMapAgentSpec
  init_args:
    checkpoint: runs/train/bc_map/checkpoints/network.pt
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  seed: 0
  lockstep: 12     # a scene's episodes side by side, new frames encoded together: 1.30x here (docs/results.md)
out: runs/eval/apartment_bc_map
