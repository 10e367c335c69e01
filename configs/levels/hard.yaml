# Difficulty ladder, level "hard": the same single change with less room and more competition for the
# gaps: 300 m to the exit instead of 800 m, 35 veh/km/lane instead of 25, the on-ramp's acceleration lane
# at 100 m (instead of 250 m), so that merging ramp traffic fights for the target lane's gaps right where
# the ego must change. A rule that waits for a safe TTC gap sometimes runs out of road, but a tuned TTC
# rule still succeeds on about 97% of the tuning seeds (README, "Difficulty ladder"): "harder" is the level
# where the tuned rules fail clearly.
env:
  distance_to_exit: 300.0
  traffic_density: 35.0
  onramp_position: 100.0
