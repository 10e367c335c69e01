# Difficulty ladder, level "two_changes": 4 lanes, the ego starts two lanes left of the target lane, so it
# needs two gaps in a row over the default 800 m (the same as configs/two_lane_changes.yaml).
env:
  lanes_count: 4
  start_lane_offset: 2
