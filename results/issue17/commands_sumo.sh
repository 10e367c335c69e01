# The SUMO reference of the default level (300 test seeds), the campaign's reference commands with --jobs 1, run
# one per process in results/issue17/default (TTC and gap took 36-37 min each beside other jobs; the model's two were still
# running when session 8 ended: their outputs go to reference/sumo/ when they finish):
(cd default && highway-lc evaluate --policy ttc --config configs/levels/default.yaml --threshold 3 --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/ttc.json)
(cd default && highway-lc evaluate --policy gap --config configs/levels/default.yaml --threshold 10 --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/gap.json)
(cd default && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/default.yaml --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/safe_ppo.json)
(cd default && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/default.yaml --shield --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/safe_ppo_shield.json)
(cd default/reference && highway-lc sim-to-sim --batched batched/ttc.json batched/gap.json --sumo sumo/ttc.json sumo/gap.json --out sim_to_sim_sumo)
