# Default dense scenario (the paper's setting): 3 lanes, 800 m to the exit, 25 veh/km/lane.
env:
  traffic_density: 25.0
  onramp_flow: 400.0
