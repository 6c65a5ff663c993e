# All three modules replaced by ground-truth oracles: checks everything below the learned
# modules (topological map, G_LP, episode handling). Episodes from conf/eval/apartment_episodes.yaml.
world:
  building:
    family: apartment
agent:
  explorable: oracle
  target: oracle
  distance: oracle
  switch_threshold: 0.5
evaluation:
  episodes: runs/episodes/apartment_test/episodes.json.gz
  max_steps: 500
  per_setting: 100
  seed: 0
out: runs/eval/apartment_oracle
