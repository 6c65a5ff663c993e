# All three modules replaced by ground-truth oracles: checks everything below the learned
# modules (topological map, G_LP, episode handling). Episodes from conf/eval/apartment_episodes.yaml.
world:
  building:
    family: apartment
agent:
  class_path: nrns.agent.nrns_agent.NRNSAgentSpec
  init_args:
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
    switch_threshold: 0.5
    retry_from: 1.0              # a given-up sub-goal tried again 1 m from where it was tried, as the sweep's oracle rows
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  per_setting: 100
  seed: 0
out: runs/eval/apartment_oracle
