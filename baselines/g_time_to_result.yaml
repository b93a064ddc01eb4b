# The time-to-result protocol (issue "time to result"): what a user gets per core-hour.
#   (i)  env4 from scratch, 5 seeds, 100-episode evaluations every 2.5k arm-steps: env steps and
#        wall-clock seconds (metrics.csv's wall_time) to the first evaluation >= 90 %
#        (`python -m analysis.report ... --threshold 0.9`; a run that never gets there is
#        reported as "not reached");
#   (ii) the default job (gru, trained on 1-1 + env1, zero-shot env4), 3 seeds, stopped after 30
#        minutes of wall clock (--max-wall-time 1800), then the final 200-episode test.
# Wall clock only means something with one training per core and nothing else running:
# `python -m morph.sweep baselines/g_time_to_result.yaml --workers 2` on a 2-core machine, alone.
# Each recipe under test (morph/recipes.py) is one of the variants below: `baseline` is plain SAC
# (recipe sac, the default before recipes), `morph` and `morph2` the recipes that must beat it.
experiment: g_time_to_result
description: env steps and wall clock to 90 % on env4; the default job's success after 30 min
program: morph.train
resources: {cpus: 1, gpus: 0}
args:
  backbone: gru
  preset: default
  final_eval_episodes: 200
  no_progress: true
stages:
  - name: env4-scratch
    tags: {target: env4}
    args:
      envs: [env4]
      eval_envs: [env4]
      total_steps: 60000
      eval_every: 2500
      eval_episodes: 100
    grid:
      seed: [0, 1, 2, 3, 4]
    variants:
      - name: baseline
        args: {recipe: sac}
      - name: morph
        args: {recipe: morph}
      - name: morph2
        args: {recipe: morph2}
  - name: default-job-30min
    tags: {target: env4}
    args:
      envs: ["1-1", env1]
      eval_envs: ["1-1", env1, env4]
      total_steps: 1000000
      max_wall_time: 1800
      eval_every: 10000
      eval_episodes: 50
    grid:
      seed: [0, 1, 2]
    variants:
      - name: baseline
        args: {recipe: sac}
      - name: morph
        args: {recipe: morph}
      - name: morph2
        args: {recipe: morph2}
sizes:
  full: {}
  smoke:
    args:
      preset: tiny
      eval_episodes: 2
      final_eval_episodes: 2
      set: {sac.learning_starts: 100}
    stages:
      env4-scratch: {args: {total_steps: 300, eval_every: 100}}
      default-job-30min: {args: {total_steps: 300, max_wall_time: 30, eval_every: 100}}
    grid:
      seed: [0]
