"""Compare thresholds of the actuator trigger (97) on the thesis's tracking run, in-process.

Each run loads the preset ``track_etc`` with overrides, as ``auv-etc sim --set`` would,
runs it on the deterministic engine and reads its summary: the actuator updates of each
input channel against the final distance to the reference. Run it from the checkout with
``python doc/examples/compare_triggers.py``.
"""
from auv_sim.engine import run_scenario
from auv_sim.results.summary import summarize
from auv_sim.scenario import load_scenario

print(f'{"C":>5}  {"tau_u updates":>13}  {"tau_r updates":>13}  {"final distance [m]":>18}')
for C in (0.05, 0.1, 0.2):
    scenario = load_scenario('track_etc', [f'actuator_trigger.C=[{C},{C}]'])
    auv = summarize(run_scenario(scenario))['vehicles']['auv']
    updates = auv['actuator_updates']
    print(f'{C:5.2f}  {updates["tau_u"]["count"]:13d}  {updates["tau_r"]["count"]:13d}'
          f'  {auv["final_distance_m"]:18.4f}')
