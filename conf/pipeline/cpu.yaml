# The whole study on a 2-core CPU: `nrns reproduce --config conf/pipeline/cpu.yaml --out DIR`.
# Apartment scenes (Gibson-like), 120x160 frames, noise off; every stage is the nrns command
# a user would run by hand (printed as it starts); rerun to finish, finished stages are skipped.
videos:
  family: apartment
  frame_height: 120
  frame_width: 160
  scenes: 20
  videos_per_scene: 10
  val_scenes: 5
  val_videos_per_scene: 8
encoder:
  epochs: 5
  input_height: 48
  input_width: 64
  finetune:            # FixRes: one epoch more at the size the agent runs it at (docs/results.md, twenty-sixth pass)
    epochs: 1
    input_height: 96
    input_width: 128
  stop_similarities:   # its likeness runs higher: each row's stop where it passes the 48x64 encoder's share of views 1-2 m short of the goal, facing it (twenty-eighth pass)
    G_EA + G_T learned: 0.975
    all learned: 0.975
    random frontier: 0.975
    all learned + last mile: 0.94
target:
  epochs: 30
  samples_per_scene: 10000
distance:
  epochs: 6            # best rank accuracy at epochs 3-5 of 10 in every run so far
  samples_per_scene: 1000
bc:
  epochs: 6            # val loss lowest at epoch 5 of 10, accuracy within 0.005 of epoch 9's (twenty-seventh pass)
  samples_per_scene: 50
  models: [bc]         # BC w/ ResNet + GRU, the paper's stronger baseline; [bc, bc_map] adds + Metric Map (~25 min)
episodes:
  scenes: 50
  per_setting: 100
  seed: 0              # --episodes.seed N: other starts and goals in the same test scenes
evaluation:
  max_steps: 500
  workers: null        # every core
  record: failures
  encoder_runtime: onnx-int8   # the agents' encoder on 8-bit integers, calibrated on the train videos: the same success on val, 1.3x the steps a second (docs/results.md, thirtieth pass)
  transfer: [runs/reproduce/cpu_home]   # Table 4: the home study's agent on these episodes (once trained)
out: runs/reproduce/cpu
