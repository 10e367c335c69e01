# Four lanes, two lane changes to the exit lane.
env:
  lanes_count: 4
  start_lane_offset: 2
