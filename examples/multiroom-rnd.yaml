# PPO + RND on MiniGrid's MultiRoom-N4-S5: four small rooms joined by closed doors, the goal
# in the last one, a reward only on reaching it. Plain PPO rarely gets there; RND's bonus for
# unfamiliar observations drives the agent through the doors (the settings of the demo-rnd
# preset, which solves this layout in about 100k steps).
#
#   explab train examples/multiroom-rnd.yaml
#   explab train examples/multiroom-rnd.yaml seed=1 ppo.lr=3e-4     # key=value overrides win
#
# Any key left out keeps its default; src/explab/config.py lists them all.

name: multiroom-rnd          # the run goes to <run_root>/<name>/seed_<seed>/
seed: 0
total_steps: 300000          # environment steps, summed over all envs
run_root: runs

algo: ppo                    # ppo, a2c, dqn or random (`explab list algos`)

env:
  id: minigrid:MiniGrid-MultiRoom-N4-S5-v1
  num_envs: 16

minigrid:                    # the suite's own section
  obs: symbolic              # the 7x7x3 partial view; rgb for pixels
  layout_seed: 1             # the same layout every episode; null draws a new one each time

model:
  hidden: [64, 64]           # the encoder is picked from the observation's shape

ppo:
  num_steps: 128             # rollout length per env: 16 x 128 = 2048 steps per update
  lr: 5.0e-4
  epochs: 4
  num_minibatches: 4
  ent_coef: 0.01
  gamma: 0.99                # extrinsic (episodic) discount

intrinsic:                   # what every bonus shares
  method: rnd                # none, rnd, icm, or one you register (`explab list intrinsic`)
  normalize: true            # scale the bonus by the running std of its discounted return
  gamma: 0.99                # intrinsic (non-episodic for RND) discount
  ext_coef: 1.0              # advantage = ext_coef * A_E + int_coef * A_I
  int_coef: 1.0
  warmup_steps: 64           # random steps per env that initialise observation normalisation
  rnd:                       # the method's own section
    lr: 1.0e-4
    update_proportion: 0.25  # the predictor trains on a quarter of each batch

eval:
  every_steps: 25000
  episodes: 50
  num_envs: 10
