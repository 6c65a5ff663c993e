# The rows of the paper's Tables 1/2 that nrns builds from passive video, over
# conf/sweep/ablation.yaml (its agent and oracles): `--config conf/sweep/ablation.yaml
# --config conf/sweep/table1.yaml`. The BC baseline is its own evaluation (conf/eval/bc.yaml),
# "w/ noise" a study with conf/sim/noisy.yaml (conf/pipeline/cpu_noisy.yaml).
rows:
  - name: all learned
    approach: &checked_stop
      confirm: true
      scan: true
      stop_similarity: 0.96
      head_back: true
      head_back_to: likeness
      head_back_reach: 0.125
      likeness_stride: 2
  - name: random frontier
    distance:
      class_path: nrns.agent.modules.RandomDistance
    approach: *checked_stop
