# Difficulty ladder, level "harder_paper_reward": level "harder" (configs/levels/harder.yaml) with the paper's reward:
# no cost for missing the exit (missed_exit_reward 0, the default). Kept to show why harder.yaml adds that
# term: trained on this reward, PPO learns to skip the exit on this level (README, "Difficulty ladder").
env:
  distance_to_exit: 200.0
  traffic_density: 45.0
  onramp_position: 20.0
