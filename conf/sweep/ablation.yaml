# The paper's Table 3: which module limits NRNS. Every row starts from `agent` and swaps
# modules for ground-truth oracles. Checkpoints from `nrns train fit` (conf/train/), episodes
# from conf/eval/apartment_episodes.yaml. Resumable: rerun the same command to finish.
world:
  building:
    family: apartment
agent:
  distance_checkpoint: runs/train/distance/checkpoints/network.pt
  target_checkpoint: runs/train/target/checkpoints/network.pt
  switch_threshold: 0.5
rows:
  - name: all oracle
    explorable: oracle
    target: oracle
    distance: oracle
  - name: G_EA learned
    explorable: learned
    target: oracle
    distance: oracle
  - name: G_EA + G_T learned
    explorable: learned
    target: learned
    distance: oracle
  - name: all learned
    explorable: learned
    target: learned
    distance: learned
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  per_setting: 100
  seed: 0
out: runs/sweep/ablation
