# The paper's scale, for a machine with a GPU: 480x640 frames, more videos, ~1000 episodes
# per setting. `nrns reproduce --config conf/pipeline/gpu.yaml --out DIR`; training runs on
# the GPU (Lightning's accelerator: auto), the evaluation on every CPU core.
videos:
  family: apartment
  frame_height: 480
  frame_width: 640
  scenes: 72
  videos_per_scene: 50
  val_scenes: 14
  val_videos_per_scene: 20
encoder:
  epochs: 20
  input_height: 96
  input_width: 128
target:
  epochs: 30
  samples_per_scene: 20000
distance:
  epochs: 20
  samples_per_scene: 5000
bc:
  epochs: 20
  samples_per_scene: 50
episodes:
  scenes: 50
  per_setting: 1000
  seed: 0
evaluation:
  max_steps: 500
  workers: null
  record: failures
out: runs/reproduce/gpu
