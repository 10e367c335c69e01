# Difficulty ladder, level "hard": the same single change with less room and more competition for the
# gaps: 300 m to the exit instead of 800 m, 35 veh/km/lane instead of 25, the on-ramp's acceleration lane
# at 100 m (instead of 250 m), so that merging ramp traffic fights for the target lane's gaps right where
# the ego must change. A rule that waits for a safe TTC gap runs out of road (issue 17: TTC(3) 90%
# success / 2.5% collisions on 40 episodes); measured on the tuning seeds in the README ("Difficulty ladder").
env:
  distance_to_exit: 300.0
  traffic_density: 35.0
  onramp_position: 100.0
