# Overlay: the paper's "w/ noise" setting, actuation and pose-sensor noise both on.
# Use after a family config: --config conf/sim/apartment.yaml --config conf/sim/noisy.yaml
world:
  noise:
    actuation: true
    sensor: true
    multiplier: 1.0
