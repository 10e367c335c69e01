# Difficulty ladder, level "two_changes_short": two changes in little room: 4 lanes, the ego starts two
# lanes left of the target lane (as "two_changes") but 300 m before the exit (instead of 800 m), at 35
# veh/km/lane (instead of 25), with the on-ramp's acceleration lane at 100 m (as "hard"): a driver in the
# inner lanes who must cross two lanes of dense traffic to take an exit close ahead. Why rules fail: the
# ego needs two acceptable gaps in a row, each found while the road runs out; a strict rule waits too long
# and misses the exit, a lax one accepts a closing gap on one of the two changes and collides. The task
# stays feasible: changing at once behind the safety shield reaches the exit lane on every tuning seed.
# Measured on 300 tuning seeds in the README ("Difficulty ladder"; bash scripts/levels.sh).
env:
  lanes_count: 4
  start_lane_offset: 2
  distance_to_exit: 300.0
  traffic_density: 35.0
  onramp_position: 100.0
  # Not in the paper's reward: missing the exit costs as much as half a collision. Without it, passing
  # the exit in the wrong lane costs only the lane term for a few seconds, less than a risky change:
  # on level harder, PPO trained on the paper's reward learned to skip the exit (README; not trained here).
  missed_exit_reward: -50.0
