# Light traffic: for debugging and curricula.
env:
  traffic_density: 10.0
  onramp_flow: 200.0
