# Passive videos in large homes (Matterport3D-like), noise off. Paper scale: ~1k training
# instances per scene from 19k videos; raise videos.scenes / videos_per_scene for that.
world:
  building:
    family: home
  camera:
    height: 120
    width: 160
    hfov_deg: 120.0
    sensor_height: 1.25
  noise:
    actuation: false
    sensor: false
videos:
  split: train
  scenes: 20
  videos_per_scene: 10
  points: [2, 4]
  max_segment_actions: 500
  seed: 0
out: runs/data/home_videos
