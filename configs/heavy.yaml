# Heavier traffic than the default: near-jammed gaps, more competition from ramp and exit traffic.
env:
  traffic_density: 35.0
  onramp_flow: 600.0
  exit_fraction: 0.3
