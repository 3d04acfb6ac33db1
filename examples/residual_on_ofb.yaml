# A residual agent on top of Theorem 3's controller (mm_instant_ofb) instead of mm_instant:
#   phantom-mmac train --task residual --algo sac --seed 0 --config examples/residual_on_ofb.yaml
env:
  base: mm_instant_ofb
