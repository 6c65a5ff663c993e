# The BC w/ ResNet + GRU baseline (checkpoint from nrns train fit --config conf/train/bc.yaml).
world:
  building:
    family: apartment
agent:
  class_path: nrns.agent.behavior.BCAgentSpec
  init_args:
    checkpoint: runs/train/bc/checkpoints/network.pt
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  seed: 0
  lockstep: 12     # a scene's episodes side by side, new frames encoded together: 1.10x with the 96x128 encoder (docs/results.md, twenty-eighth pass)
out: runs/eval/apartment_bc
