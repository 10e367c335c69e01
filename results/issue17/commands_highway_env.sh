# The highway-env reference of the default level (run in results/issue17/default, the campaign's reference
# step's own commands with --jobs 1, two at a time; the gap rule's ran in the next session), then the tables:
(cd default && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/default.yaml --shield --episodes 1000 --seed 20000000 --backend highway-env --jobs 1 --no-progress --json reference/highway-env/safe_ppo_shield.json)
(cd default && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/default.yaml --episodes 1000 --seed 20000000 --backend highway-env --jobs 1 --no-progress --json reference/highway-env/safe_ppo.json)
(cd default && highway-lc evaluate --policy ttc --config configs/levels/default.yaml --threshold 3 --episodes 1000 --seed 20000000 --backend highway-env --jobs 1 --no-progress --json reference/highway-env/ttc.json)
(cd default && highway-lc evaluate --policy gap --config configs/levels/default.yaml --threshold 10 --episodes 1000 --seed 20000000 --backend highway-env --jobs 1 --no-progress --json reference/highway-env/gap.json)
(cd default/reference/highway-env && highway-lc paired --policy safe_ppo_shield.json --against ttc.json gap.json --out paired)
(cd default/reference/highway-env && highway-lc paired --policy safe_ppo.json --against ttc.json gap.json --out paired_noshield)
(cd default/reference && highway-lc sim-to-sim --highway-env highway-env/safe_ppo_shield.json highway-env/safe_ppo.json highway-env/ttc.json highway-env/gap.json --batched batched/safe_ppo_shield.json batched/safe_ppo.json batched/ttc.json batched/gap.json --out sim_to_sim)
