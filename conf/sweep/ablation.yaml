# The paper's Table 3: which module limits NRNS. Every row starts from the learned `agent`
# and swaps the modules it names for the ground-truth `oracles`. Checkpoints from
# `nrns train fit` (conf/train/), episodes from conf/eval/apartment_episodes.yaml.
# Resumable: rerun the same command to finish.
world:
  building:
    family: apartment
agent:
  explorable:
    class_path: nrns.agent.modules.DepthExplorableArea
  target:
    class_path: nrns.agent.modules.LearnedTarget
    init_args:
      checkpoint: runs/train/target/checkpoints/network.pt
  distance:
    class_path: nrns.agent.modules.LearnedDistance
    init_args:
      checkpoint: runs/train/distance/checkpoints/network.pt
  switch_threshold: 0.5
oracles:
  explorable:
    class_path: nrns.agent.modules.OracleExplorableArea
    init_args:
      detour: 1.5
      sector_rays: 3           # rays 5 degrees apart: a corridor between two directions (docs/results.md, twenty-first pass)
  target:
    class_path: nrns.agent.modules.OracleTarget
    init_args:
      sight_distance: 2.0
  distance:
    class_path: nrns.agent.modules.OracleDistance
rows:
  - name: all oracle
    oracle: [explorable, target, distance]
    retry_from: 1.0                   # rows with the oracle's G_D: a given-up sub-goal tried again 1 m away (docs/results.md, twenty-first pass)
  - name: G_EA learned
    oracle: [target, distance]
    retry_from: 1.0
  - name: G_EA + G_T learned
    oracle: [distance]
    retry_from: 1.0
    approach: &checked_stop           # a learned G_T's stop: two near sightings, a view alike the goal's
      confirm: true
      scan: true                      # the view alike looked for all around, 15 degrees at a time
      stop_similarity: 0.96           # chosen on the val episodes (docs/results.md, tenth pass)
      head_back: true                 # as the steps run out, head back
      head_back_to: likeness          # to where the view was most alike the goal image (thirty-first pass)
      head_back_reach: 0.125          # within half a step of it (thirty-second pass)
      likeness_stride: 2              # every other step's view: val 204 -> 203 of 400, 0.78x the time (thirty-fifth pass)
  - name: all learned
    approach: *checked_stop
  - name: all learned + last mile     # beyond the paper: the view aligned with the goal image for the last metres
    last_mile:
      min_switch: 0.5                 # only where G_T half believes the goal in sight
      within: 1.5                     # and places it within 1.5 m (a dense fix takes 0.1-0.2 s)
      dense:                          # dense alignment; without it, SIFT keypoints and PnP
        min_correlation: 0.8          # (keypoints: sift, behind_heading_deg: 30: docs/results.md)
    approach:                         # the stop it was measured with (ninth pass): the fix confirms it
      confirm: true
      stop_similarity: 0.915
      head_back: true
      head_back_to: likeness          # val easy 74.5 -> 79.5 (thirty-first pass)
      head_back_reach: 0.125
      likeness_stride: 2              # val 258 -> 255 of 400, 0.72x the time (thirty-fifth pass)
  - name: random frontier             # the baseline: G_D replaced by a random pick
    distance:
      class_path: nrns.agent.modules.RandomDistance
    approach: *checked_stop
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  per_setting: 100
  seed: 0
out: runs/sweep/ablation
