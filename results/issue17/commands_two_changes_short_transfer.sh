#!/bin/bash
# How results/issue17/two_changes_short_transfer/ was made (session 10). One command reruns all of it on a fresh
# machine (5 trainings of 2 M steps fine-tuning the shipped model, two side by side, ~40 min on 2 cores, then
# the evaluations, ~10 min):
#
#   highway-lc experiment --spec configs/experiments/two_changes_short_transfer.yaml --out results/issue17_two_changes --train-jobs 2
#
# What ran here, in /work/runs/i17/campaign_tt (a scratch --out, its outputs copied into the repo):
# - tuning: the two_changes_short probe's tuning files (results/issue17/two_changes_short_probe/tuning/, the same
#   argv: 300 batched tuning seeds), copied in; the experiment skipped them.
# - first, the shipped model as it is on the level's 200 validation seeds (the spec's "75.5% success behind the
#   shield"; 67.0% / 9.5% without it), in /work/runs/i17/tc_transfer, copied to
#   two_changes_short_transfer/reference/batched/validation_before_fine_tuning{_shield,}.json:
(cd /work/runs/i17/tc_transfer && highway-lc evaluate --policy default_curriculum.zip --shield --config configs/levels/two_changes_short.yaml --episodes 200 --seed 15000000 --backend batched --no-progress --json val_dc_shield.json)
(cd /work/runs/i17/tc_transfer && highway-lc evaluate --policy default_curriculum.zip --config configs/levels/two_changes_short.yaml --episodes 200 --seed 15000000 --backend batched --no-progress --json val_dc.json)
# - transfer seed 0 ran first, by hand, as a probe, with the experiment's argv except `--init-model
#   default_curriculum.zip` (a copy of results/issue17/default_curriculum/safe_ppo.zip, the same bytes as the
#   shipped model the experiment's `--init-model pretrained` loads: sha256 eac89ebf..., in its init_model.json),
#   then copied to runs/transfer_seed0; the experiment skipped it (finished):
(cd /work/runs/i17/tc_transfer && highway-lc train --config configs/ppo_paper.yaml --out runs/transfer_rp10_seed0 --seed 0 --timesteps 2000000 --backend batched --n-envs 64 --init-model default_curriculum.zip --set shield_penalty=-10.0 --set env.terminate_on_success=true --set eval_freq=100000 --set checkpoint_freq=100000 --set n_steps=64 --set batch_size=256 --set learning_rate=4e-4 --set 'env={"lanes_count": 4, "start_lane_offset": 2, "distance_to_exit": 300.0, "traffic_density": 35.0, "onramp_position": 100.0, "missed_exit_reward": -50.0}' --no-progress)
# - then the experiment command (its steps, with their argv, in steps.json), stopped once after it had started
#   seeds 1 and 2 (to drop its --no-shield group from the spec: CPU), which ran to the end; rerun, it skipped them:
(cd /work/runs/i17 && highway-lc experiment --spec configs/experiments/two_changes_short_transfer.yaml --out campaign_tt --train-jobs 2)
# Outputs copied into results/issue17/two_changes_short_transfer/ (no models but the chosen safe_ppo.zip, no logs,
# checkpoints or tensorboard files); the experiment's summary is results/issue17/summary_two_changes_short_transfer.md.
#
# Then, in the level directory (campaign_tt/two_changes_short): the shield's own rule and the shipped model before
# fine-tuning on the same 1,000 test seeds (default_curriculum.zip: a copy of the shipped model, the same bytes,
# policy_sha256 in the JSONs), and the paired tables:
(cd /work/runs/i17/campaign_tt/two_changes_short && highway-lc evaluate --policy masked-change --shield --config configs/levels/two_changes_short.yaml --episodes 1000 --seed 20000000 --backend batched --no-progress --json reference/batched/masked_change_shield.json)
(cd /work/runs/i17/campaign_tt/two_changes_short && highway-lc evaluate --policy default_curriculum.zip --shield --config configs/levels/two_changes_short.yaml --episodes 1000 --seed 20000000 --backend batched --no-progress --json reference/batched/before_fine_tuning_shield.json)
(cd /work/runs/i17/campaign_tt/two_changes_short && highway-lc evaluate --policy default_curriculum.zip --config configs/levels/two_changes_short.yaml --episodes 1000 --seed 20000000 --backend batched --no-progress --json reference/batched/before_fine_tuning.json)
(cd results/issue17/two_changes_short_transfer/reference/batched && highway-lc paired --policy safe_ppo_shield.json --against masked_change_shield.json before_fine_tuning_shield.json --out paired_masked_change_and_before --bootstrap-reps 50000)
(cd results/issue17/two_changes_short_transfer/reference/batched && highway-lc paired --policy safe_ppo.json --against before_fine_tuning.json masked_change_shield.json --out paired_noshield_vs_before --bootstrap-reps 50000)
# The GIF (highway-env, no shield: the policy's own two changes; 2 policy changes, success, 0 interventions):
(cd results/issue17/two_changes_short_transfer && highway-lc render --policy safe_ppo.zip --config configs/levels/two_changes_short.yaml --seed 20000002 --max-seconds 20 --out ../../../docs/two_changes_short_policy.gif)
# highway-env spot check of the chosen model: the first 100 test seeds on batched and highway-env, with and without the
# shield (in the level directory, then copied), then sim-to-sim:
(cd /work/runs/i17/campaign_tt/two_changes_short && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/two_changes_short.yaml --episodes 100 --seed 20000000 --backend batched --no-progress --json spot_highway_env/batched/safe_ppo.json)
(cd /work/runs/i17/campaign_tt/two_changes_short && highway-lc evaluate --policy safe_ppo.zip --shield --config configs/levels/two_changes_short.yaml --episodes 100 --seed 20000000 --backend batched --no-progress --json spot_highway_env/batched/safe_ppo_shield.json)
(cd /work/runs/i17/campaign_tt/two_changes_short && highway-lc evaluate --policy safe_ppo.zip --config configs/levels/two_changes_short.yaml --episodes 100 --seed 20000000 --backend highway-env --no-progress --json spot_highway_env/highway-env/safe_ppo.json)
(cd /work/runs/i17/campaign_tt/two_changes_short && highway-lc evaluate --policy safe_ppo.zip --shield --config configs/levels/two_changes_short.yaml --episodes 100 --seed 20000000 --backend highway-env --no-progress --json spot_highway_env/highway-env/safe_ppo_shield.json)
(cd results/issue17/two_changes_short_transfer/spot_highway_env && highway-lc sim-to-sim --highway-env highway-env/*.json --batched batched/*.json --out .)
# The --no-shield group (3 seeds), added back to the spec after the above: the experiment command again (it skipped
# every finished step, trained no_shield seeds 0-2 two at a time and evaluated them, then rewrote the tables):
(cd /work/runs/i17 && highway-lc experiment --spec configs/experiments/two_changes_short_transfer.yaml --out campaign_tt --train-jobs 2)
