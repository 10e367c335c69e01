# Difficulty ladder, level "harder": one change, but a short weaving section in heavy traffic: the exit
# is 200 m from the ego's start (instead of 800 m), 45 veh/km/lane on the main road (instead of 25; dense
# but still flowing) and the on-ramp's acceleration lane starts at 20 m, so ramp traffic merges into the
# target lane over the very stretch where the ego must change (the layout of a cloverleaf interchange,
# where the entry and the exit share a short auxiliary section). Why rules fail: the gaps in the target
# lane are short and few, and the road runs out within about 8 s at speed; a rule that waits for a safe
# TTC or gap and keeps following its own lane's leader does not slow down to line up with a gap, so it
# misses the exit; a rule that accepts short gaps collides. The task stays feasible: changing at once
# behind the safety shield (which aborts unsafe changes) reaches the exit lane on every tuning seed.
# Measured on 300 tuning seeds in the README ("Difficulty ladder"; bash scripts/levels.sh).
env:
  distance_to_exit: 200.0
  traffic_density: 45.0
  onramp_position: 20.0
  # Not in the paper's reward: missing the exit costs as much as half a collision. Without it, passing
  # the exit in the wrong lane costs only the lane term for a few seconds, less than a risky change:
  # trained on the paper's reward, PPO learned to skip the exit here (77-83% success behind the shield on
  # the test seeds, below the tuned TTC rule's 92%; configs/levels/harder_paper_reward.yaml, README).
  missed_exit_reward: -50.0
