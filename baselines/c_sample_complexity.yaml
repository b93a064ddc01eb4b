# Paper Sec. V-A, Figs. 5 and 6: env-steps to reach 90 % success.
#   4-link arm (env1): from scratch vs pretrained on 3 links (about 35 % fewer samples) and on
#   2 links (around 2 % fewer);
#   3-link arm (env4): from scratch vs pretrained on 2 links and on 4 links (nearly 10x fewer).
# Pretraining arms: 2 links '1-1', 3 links env4, 4 links env1. The threshold is applied by
# `python -m analysis.report` to the periodic success_rate on the target (tag `target`).
experiment: c_sample_complexity
description: sample complexity to 90 % success, from scratch vs pretrained on N +- x links
program: morph.train
resources: {cpus: 1, gpus: 0}
args:
  preset: paper
  recipe: sac                # plain SAC, as in the paper (morph/recipes.py)
  eval_every: 10000
  eval_episodes: 50          # periodic evaluations (curves, sample complexity)
  final_eval_episodes: 200   # the paper's test: 200 episodes per arm
  no_progress: true
grid:
  backbone: [gru]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
stages:
  - name: pretrain
    args:
      total_steps: 1000000
      eval_envs: ["1-1", env4, env1]
    variants:
      - name: train-2
        args: {envs: ["1-1"]}
      - name: train-3
        args: {envs: [env4]}
      - name: train-4
        args: {envs: [env1]}
  - name: finetune-4link
    tags: {target: env1}
    args:
      envs: [env1]
      eval_envs: [env1]
      total_steps: 500000
    variants:
      - name: scratch
      - name: pretrained-3
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-3}}
        args: {finetune: full}
      - name: pretrained-2
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-2}}
        args: {finetune: full}
  - name: finetune-3link
    tags: {target: env4}
    args:
      envs: [env4]
      eval_envs: [env4]
      total_steps: 500000
    variants:
      - name: scratch
      - name: pretrained-2
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-2}}
        args: {finetune: full}
      - name: pretrained-4
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-4}}
        args: {finetune: full}
sizes:
  full: {}
  # The morph rows, CPU-sized, one core per run: the default recipe (morph2, morph/recipes.py)
  # at the gru's default preset, 5 seeds; 60k arm-steps of pretraining per arm and 40k on each
  # target, evaluated every 2.5k steps (morph2 first reads 90 % on the 3-link arm from scratch at
  # about 17.5k, so a 10k grid could not resolve a pretrained model's gain). About 1 h per seed on
  # one core of a 2-core CPU.
  cpu-morph:
    args:
      preset: default
      recipe: morph2
    grid:
      seed: [0, 1, 2, 3, 4]
    stages:
      pretrain: {args: {total_steps: 60000}}
      finetune-4link: {args: {total_steps: 40000, eval_every: 2500}}
      finetune-3link: {args: {total_steps: 40000, eval_every: 2500}}
  # The reproduction rows, CPU-sized as the cpu sizes of a_transfer_2+4_to_3.yaml and
  # b_transfer_3_to_4.yaml: plain SAC (the paper's recipe) at the gru's default preset (the
  # paper's 4 x 1024 networks need a GPU), 5 seeds, 150k arm-steps of pretraining per arm and 60k
  # on each target, evaluated every 5k steps there. About 3 x 75 + 4 x 30 min per seed on one core
  # of a 2-core CPU; one seed at a time (--where seed=0), which the scheduler runs as each
  # pretraining followed by the fine-tunes that start from it, the scratch baselines last.
  cpu:
    args:
      preset: default
    grid:
      seed: [0, 1, 2, 3, 4]
    stages:
      pretrain: {args: {total_steps: 150000}}
      finetune-4link: {args: {total_steps: 60000, eval_every: 5000}}
      finetune-3link: {args: {total_steps: 60000, eval_every: 5000}}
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
