# The learning check of the SAC core (not a figure of the paper): every backbone from scratch on
# env4 (3 links of L, no noise) at its CPU-sized default preset, evaluated on 200 episodes every
# 5k arm-steps, so that `python -m analysis.report` gives the env steps (and the wall time in
# metrics.csv) to 90 % success. The paper's figure to beat: 95 % on the 3-link arm trained alone.
experiment: f_learning_env4
description: each backbone from scratch on env4 at its default preset; env steps to 90 % success
program: morph.train
resources: {cpus: 1, gpus: 0}
args:
  preset: default
  recipe: sac                # plain SAC, as in the paper (morph/recipes.py)
  envs: [env4]
  eval_envs: [env4]
  eval_every: 5000
  eval_episodes: 200
  final_eval_episodes: 200
  no_progress: true
tags: {target: env4}
grid:
  backbone: [gru, mlp, gnn, transformer]
  seed: [0, 1, 2]
stages:
  - name: scratch
    args: {total_steps: 150000}
sizes:
  full: {}
  # mlp and gru, one seed: about 20 min (mlp) and 45 min (gru) on one core of a 2-core CPU.
  quick:
    grid: {backbone: [mlp, gru], seed: [0]}
    stages: {scratch: {args: {total_steps: 90000}}}
  # gnn and transformer, one seed, 60k steps: about 2 h each on one core of a 2-core CPU
  # (8-12 env steps/s); the two run side by side with --workers 2.
  quick-graph-attention:
    grid: {backbone: [gnn, transformer], seed: [0]}
    stages: {scratch: {args: {total_steps: 60000}}}
  # The backbone comparison's first cell (graph vs sequence): every backbone at its default
  # preset (the gnn's gated graph network and the one-layer transformer, whose updates cost about
  # what the gru's does) on one recipe, the default one, morph2 (morph/recipes.py), 3 seeds, 40k
  # steps, the time-to-result protocol's evaluations (100 episodes every 2.5k steps). Run with
  # --workers 2 on a 2-core CPU (one training per core).
  morph:
    args: {recipe: morph2, eval_every: 2500, eval_episodes: 100}
    stages: {scratch: {args: {total_steps: 40000}}}
  # The same cell at matched parameters: the gnn and the transformer sized to the gru's
  # actor + 2 critics (265,412 parameters) within 20 %, each network within 20 % of the gru's
  # (tests/sweep/test_sweep_spec.py checks it): the gnn with a layer of its own per round at
  # hidden 60 (91,742 / 91,861), the transformer with 2 layers at d_model 72, ff 144 (85,394 /
  # 90,793). In the report they are the cell's second gnn and transformer groups, told apart by
  # their networks.
  morph-matched-gnn:
    args: {recipe: morph2, eval_every: 2500, eval_episodes: 100,
           set: {backbone.hidden: 60, backbone.shared_rounds: false}}
    grid: {backbone: [gnn]}
    stages: {scratch: {args: {total_steps: 40000}}}
  morph-matched-transformer:
    args: {recipe: morph2, eval_every: 2500, eval_episodes: 100,
           set: {backbone.layers: 2, backbone.d_model: 72, backbone.ff: 144}}
    grid: {backbone: [transformer]}
    stages: {scratch: {args: {total_steps: 40000}}}
  # The transformer at its default preset with the temperature starting at 0.03 instead of 1
  # (sac.init_alpha): on the gru, morph2 with init_alpha 0.03 rose later but had no long dip
  # (docs/results/probes, m2-alpha003); does it also spare the transformer its collapse?
  morph-transformer-alpha003:
    args: {recipe: morph2, eval_every: 2500, eval_episodes: 100,
           set: {sac.init_alpha: 0.03}}
    grid: {backbone: [transformer]}
    stages: {scratch: {args: {total_steps: 40000}}}
  # The transformer at its default preset with morph2's learning rates brought back to plain
  # SAC's 3e-4 (actor and critic; gamma stays 0.98): is its collapse (and its critic-loss spikes
  # under a low temperature, size morph-transformer-alpha003) a step-size effect?
  morph-transformer-lr3e-4:
    args: {recipe: morph2, eval_every: 2500, eval_episodes: 100,
           set: {sac.actor_lr: 0.0003, sac.critic_lr: 0.0003}}
    grid: {backbone: [transformer]}
    stages: {scratch: {args: {total_steps: 40000}}}
  smoke:
    args:
      preset: tiny
      total_steps: 300
      eval_every: 100
      eval_episodes: 2
      final_eval_episodes: 2
      set: {sac.learning_starts: 100}
    grid:
      seed: [0]
