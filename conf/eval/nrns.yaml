# The NRNS agent with G_EA on depth, and G_T and G_D learned (checkpoints from nrns train fit).
world:
  building:
    family: apartment
agent:
  class_path: nrns.agent.nrns_agent.NRNSAgentSpec
  init_args:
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
    approach:               # a learned G_T's stop: two near sightings in a row, a view alike the goal's
      confirm: true
      scan: true              # the view alike is looked for all around, 15 degrees at a time
      stop_similarity: 0.96   # chosen on the val episodes (docs/results.md, tenth pass)
      head_back: true         # as the steps run out, head back
      head_back_to: likeness  # to where the view was most alike the goal image (docs/results.md, thirty-first pass)
      head_back_reach: 0.125  # within half a step of it (thirty-second pass)
      likeness_stride: 2      # every other step's view: val 204 -> 203 of 400, 0.78x the time (thirty-fifth pass)
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  seed: 0
out: runs/eval/apartment_nrns
