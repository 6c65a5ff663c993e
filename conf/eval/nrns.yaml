# The NRNS agent with learned G_EA (depth), G_T and G_D (checkpoints from nrns train fit).
world:
  building:
    family: apartment
agent:
  explorable: learned
  target: learned
  distance: learned
  distance_checkpoint: runs/train/distance/checkpoints/network.pt
  target_checkpoint: runs/train/target/checkpoints/network.pt
  switch_threshold: 0.5
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  seed: 0
out: runs/eval/apartment_nrns
