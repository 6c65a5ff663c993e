# Small apartments (3-8 rooms), like Gibson scenes. Fast CPU resolution; the paper used 480x640.
world:
  building:
    family: apartment
    room_area: [10.0, 18.0]
    loop_probability: 0.25
    wall_height: 2.6
    max_pictures_per_room: 2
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
  splits:
    train: [0, 800]
    val: [800, 900]
    test: [900, 1000]
  cell_size: 0.05
