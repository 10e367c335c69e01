# The SUMO reference of the default level (300 test seeds), the campaign's reference commands with --jobs 1, run
# one per process in results/issue17/default (TTC and gap took 36-37 min each beside other jobs; the model's two
# finished at the end of session 8 (44-47 min each)):
(cd default && highway-lc evaluate --policy ttc --config configs/levels/default.yaml --threshold 3 --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/ttc.json)
(cd default && highway-lc evaluate --policy gap --config configs/levels/default.yaml --threshold 10 --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/gap.json)
(cd default && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/default.yaml --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/safe_ppo.json)
(cd default && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/default.yaml --shield --episodes 300 --seed 20000000 --backend sumo --jobs 1 --no-progress --json reference/sumo/safe_ppo_shield.json)

# (session 8 ran the model's two from a copy of default/safe_ppo.zip, same bytes, outside the level directory, then set
#  the JSONs' "policy" to "safe_ppo.zip+shield" / "safe_ppo.zip", the labels the commands above write, so that sim-to-sim pairs them)
(cd default/reference && highway-lc sim-to-sim --batched batched/safe_ppo_shield.json batched/safe_ppo.json batched/ttc.json batched/gap.json --sumo sumo/safe_ppo_shield.json sumo/safe_ppo.json sumo/ttc.json sumo/gap.json --out sim_to_sim_sumo)
(cd default/reference && highway-lc paired --policy sumo/safe_ppo_shield.json --against sumo/ttc.json sumo/gap.json --out sumo/paired --bootstrap-reps 50000)
(cd default/reference && highway-lc paired --policy sumo/safe_ppo.json --against sumo/ttc.json sumo/gap.json --out sumo/paired_noshield --bootstrap-reps 50000)
