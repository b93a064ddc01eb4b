# Paper Sec. V-B, Table II and Fig. 7: one Rec-SAC agent per env1 ... env5 and one agent trained
# with domain randomisation over env1-5 (uniform choice per episode), each tested on env1 ... env9.
# The paper does not say how many seeds it used for this table; we use 5 (intervals need more than
# one) and 200 test episodes per environment. Step counts are chosen as in the other experiments.
experiment: d_domain_randomisation
description: per-environment agents vs one domain-randomised agent, tested on env1-9
program: morph.train
resources: {cpus: 1, gpus: 0}
args:
  preset: paper
  recipe: sac                # plain SAC, as in the paper (morph/recipes.py)
  total_steps: 1000000
  eval_every: 10000
  eval_episodes: 50          # periodic evaluations (curves, sample complexity)
  final_eval_episodes: 200   # the paper's test: 200 episodes per arm
  no_progress: true
  eval_envs: [env1, env2, env3, env4, env5, env6, env7, env8, env9]
grid:
  backbone: [gru]
  seed: [0, 1, 2, 3, 4]
stages:
  - name: train
    variants:
      - {name: env1, args: {envs: [env1]}}
      - {name: env2, args: {envs: [env2]}}
      - {name: env3, args: {envs: [env3]}}
      - {name: env4, args: {envs: [env4]}}
      - {name: env5, args: {envs: [env5]}}
      - {name: dr, args: {envs: ["choice:env1/env2/env3/env4/env5"]}}
sizes:
  full: {}
  smoke:
    args:
      preset: tiny
      total_steps: 300
      eval_every: 300
      eval_episodes: 2
      final_eval_episodes: 2
      set: {sac.learning_starts: 100}
    grid:
      seed: [0]
