# Wrote evo-reference.json (run here with evo 1.38.1 installed, `pip install evo==1.38.1`; not
# part of the test run): evo's ATE after Sim(3) Umeyama alignment and its RPE over 1 m
# stretches (consecutive pairs), as `evo_ape tum study-loop-true.tum study-loop-estimated.tum
# -as` and `evo_rpe ... -as --delta 1 --delta_unit m` print them.
import json
from evo.tools import file_interface
from evo.core import sync, metrics
gt = file_interface.read_tum_trajectory_file('study-loop-true.tum')
est = file_interface.read_tum_trajectory_file('study-loop-estimated.tum')
gt, est = sync.associate_trajectories(gt, est, max_diff=0.01)
est.align(gt, correct_scale=True)
ape = metrics.APE(metrics.PoseRelation.translation_part); ape.process_data((gt, est))
rpe_t = metrics.RPE(metrics.PoseRelation.translation_part, 1.0, metrics.Unit.meters, all_pairs=False); rpe_t.process_data((gt, est))
rpe_r = metrics.RPE(metrics.PoseRelation.rotation_angle_deg, 1.0, metrics.Unit.meters, all_pairs=False); rpe_r.process_data((gt, est))
keys = ['rmse', 'mean', 'median', 'std', 'min', 'max']
out = {'evo': '1.38.1', 'pairs': est.num_poses,
       'ate': {k: ape.get_all_statistics()[k] for k in keys},
       'rpe_translation': {k: rpe_t.get_all_statistics()[k] for k in keys},
       'rpe_rotation_deg': {k: rpe_r.get_all_statistics()[k] for k in keys},
       'rpe_pairs': len(rpe_t.error)}
print(json.dumps(out, indent=1))
