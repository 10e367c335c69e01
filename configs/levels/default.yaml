# Difficulty ladder, level "default": the shipped scenario as it is (3 lanes, one change, 800 m to the
# exit, 25 veh/km/lane, on-ramp at 250 m). A tuned TTC rule is near perfect here (README, Table II).
env: {}
