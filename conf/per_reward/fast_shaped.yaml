# @package _global_
# experiment=fast with reward=shaped (conf/config.yaml picks conf/per_reward/
# <experiment>_<reward>.yaml when it exists). The shaped reward, the change of the drive,
# is dense and learns best on a short horizon: ladder rung f099 (gamma 0.99) reached
# 18,449 test steps at 3e6 on TRP, against 10,652 for f999 (gamma 0.999); on homeo
# gamma 0.99 did not learn (6,444, below the random policy) and 0.999 did (9,736).
agent:
  gamma: 0.99
