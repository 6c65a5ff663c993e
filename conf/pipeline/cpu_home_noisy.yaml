# The "w/ noise" rows of Tables 1/2 on a 2-core CPU: `nrns reproduce --config conf/pipeline/cpu_home_noisy.yaml`.
# Home scenes, actuation and pose-sensor noise (conf/sim/noisy.yaml) in the videos and the evaluations.
videos:
  family: home
  frame_height: 120
  frame_width: 160
  scenes: 20
  videos_per_scene: 10
  val_scenes: 5
  val_videos_per_scene: 8
  noise: true
encoder:
  epochs: 5
  input_height: 48
  input_width: 64
target:
  epochs: 30
  samples_per_scene: 10000
distance:
  epochs: 6            # best rank accuracy at epochs 3-5 of 10 in every run so far
  samples_per_scene: 1000
bc: null             # Tables 1/2 have NRNS alone w/ noise: no BC baselines trained or run
episodes:
  scenes: 50
  per_setting: 100
  seed: 0              # --episodes.seed N: other starts and goals in the same test scenes
evaluation:
  max_steps: 500
  workers: null        # every core
  record: failures
  rows: table1                         # conf/sweep/table1.yaml
out: runs/reproduce/cpu_home_noisy
