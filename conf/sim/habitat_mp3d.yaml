# Matterport3D scenes in habitat-sim 0.3.x (README, "Habitat"): the NRNS authors' scene lists, the
# camera and agent of the paper at a fast resolution (480x640 for the paper's: camera.height/width).
# Use after any stage's own config: --config conf/data/apartment_videos.yaml --config conf/sim/habitat_mp3d.yaml
world:
  camera:
    height: 120
    width: 160
    hfov_deg: 120.0
    sensor_height: 1.25
  agent:
    radius: 0.18
    forward_step: 0.25
    turn_deg: 15.0
    allow_sliding: true
  noise:
    actuation: false
    sensor: false
  cell_size: 0.05
  habitat:
    scene_root: data/scene_datasets       # holds mp3d/<scene>/<scene>.glb and its .navmesh
    scene_path: mp3d/{scene}/{scene}.glb
    scene_dataset_config: null              # or mp3d/mp3d.scene_dataset_config.json where it exists
    scenes: nrns:mp3d                     # NRNS lists: 61 train, 11 val, 18 test
    floor_height: null                    # the floor of each scene's largest navigable island
    gpu_device_id: 0
