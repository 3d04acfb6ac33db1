# Overlay of switching_dqn.yaml: the switching agent on Algorithm 2 with state feedback
# (mm_instant, Theorem 2) instead of the observer. Made the shipped agent switching_dqn_sf:
#   phantom-mmac train --task switching --algo dqn --seed 0 \
#       --config phantom_mmac/train/configs/switching_dqn_sf.yaml
# Every other key is switching_dqn.yaml's.
env:
  controller: mm_instant    # θ_LS from 0.3 s (gate "wellposed"): resets now help here too
  n_candidates: 1           # keep or Algorithm 2's candidate: on tuning seeds the other 7
                            # offered candidates add < 1 % to what an oracle choice gains
