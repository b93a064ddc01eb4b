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
      # The single-environment agents train until their one training arm has plateaued (the
      # issue's protocol: "until its training arms plateau, and record the steps used"): they stop
      # once it reads >= 95 % in three periodic evaluations in a row (morph/train/plateau.py), or
      # at the size's budget; done.json records the steps and what stopped them.
      - {name: env1, args: {envs: [env1], stop_at_success: 0.95, stop_patience: 3}}
      - {name: env2, args: {envs: [env2], stop_at_success: 0.95, stop_patience: 3}}
      - {name: env3, args: {envs: [env3], stop_at_success: 0.95, stop_patience: 3}}
      - {name: env4, args: {envs: [env4], stop_at_success: 0.95, stop_patience: 3}}
      - {name: env5, args: {envs: [env5], stop_at_success: 0.95, stop_patience: 3}}
      - {name: dr, args: {envs: ["choice:env1/env2/env3/env4/env5"]}}
      # Beyond the paper: the same agent reading its tokens in units of its arm's reach
      # (sac.token_units, morph/sac/units.py), so that arms which differ only in scale look
      # alike (env6, 2 L, has half the reach of env1-3 and two thirds of env4-5's).
      - name: dr-reach
        args: {envs: ["choice:env1/env2/env3/env4/env5"], set: {sac.token_units: reach}}
sizes:
  full: {}
  # The reproduction rows, CPU-sized as the other experiments' cpu sizes: plain SAC (the paper's
  # recipe) at the gru's default preset, 5 seeds, a budget of 150k arm-steps per agent (the
  # single-environment agents stop earlier once they plateau, see above), evaluated on all nine
  # environments. The paper's table is the five single-environment agents and dr: select them,
  # e.g. --where condition=dr --where seed=0 (dr-reach is beyond the paper). Up to about 80 min
  # per run on one core of a 2-core CPU.
  cpu:
    args:
      preset: default
      total_steps: 150000
    grid:
      seed: [0, 1, 2, 3, 4]
  # The morph rows, CPU-sized, one core per run, resumable across sessions: the default recipe
  # (morph2, morph/recipes.py) at each backbone's default preset, 100k arm-steps per agent (the
  # default job's 2+4-link agent passes the paper's figures by 70-80k), evaluations every 10k
  # steps on 50 episodes per environment, the final test on 200. The gru's rows are the paper
  # experiment's morph rows; the other backbones make the backbone comparison's domain-
  # randomisation cell (baselines/e_backbones.yaml). Select with --where, e.g. the randomised
  # agents first: --where condition=dr --where backbone=gru. About 40 min per gru run on one
  # core of a 2-core CPU (the nine-environment evaluations included).
  cpu-morph:
    args:
      preset: default
      recipe: morph2
      total_steps: 100000
    grid:
      backbone: [gru, mlp, gnn, transformer]
      seed: [0, 1, 2, 3, 4]
  # The backbone comparison's randomisation cell at matched parameters: cpu-morph with the gnn
  # and the transformer resized as in baselines/f_learning_env4.yaml's morph-matched-* (each
  # network within 20 % of the gru's), 3 seeds; run the randomised agents: --where condition=dr.
  cpu-morph-matched-gnn:
    args:
      preset: default
      recipe: morph2
      total_steps: 100000
      set: {backbone.hidden: 60, backbone.shared_rounds: false}
    grid: {backbone: [gnn], seed: [0, 1, 2]}
  cpu-morph-matched-transformer:
    args:
      preset: default
      recipe: morph2
      total_steps: 100000
      set: {backbone.layers: 2, backbone.d_model: 72, backbone.ff: 144}
    grid: {backbone: [transformer], seed: [0, 1, 2]}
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
