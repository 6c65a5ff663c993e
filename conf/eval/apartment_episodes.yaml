# Test episodes in apartment test scenes: 100 per setting here; the paper used about 1000.
world:
  building:
    family: apartment
episodes:
  split: test
  scenes: 50
  per_setting: 100
  attempts_per_episode: 2000
  min_clearance: 0.1
  seed: 0
out: runs/episodes/apartment_test
