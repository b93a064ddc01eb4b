# Paper Sec. V-A, Fig. 4: train Rec-SAC on the 3-link arm alone (95 % success), test zero-shot on
# the 4-link arm (51 %), then fine-tune on it versus training the 4-link arm from scratch.
# The paper's scratch agent had one hidden layer fewer; here both use the same network (the
# like-for-like comparison), which the paper says makes scratch training slower still.
# Arms: 3 links env4, 4 links env1. Step counts are chosen as in a_transfer_2+4_to_3.yaml.
experiment: b_transfer_3_to_4
description: train on 3 links, zero-shot and fine-tune on 4 links vs from scratch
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
      eval_envs: [env4, env1]
    variants:
      - name: train-3
        args: {envs: [env4]}
  - name: finetune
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
sizes:
  full: {}
  # The morph rows, CPU-sized, one core per run: the default recipe (morph2, morph/recipes.py)
  # at the gru's default preset, 5 seeds; 60k arm-steps on the 3-link arm (morph2 first reads
  # 90 % there at about 17.5k and 99-100 % at 60k) and 40k of fine-tuning or from-scratch training
  # on the 4-link arm, evaluated every 5k steps for the curves. About 15 + 2 x 12 min per seed on
  # one core of a 2-core CPU.
  cpu-morph:
    args:
      preset: default
      recipe: morph2
    grid:
      seed: [0, 1, 2, 3, 4]
    stages:
      pretrain: {args: {total_steps: 60000}}
      finetune: {args: {total_steps: 40000, eval_every: 5000}}
  # The reproduction rows, CPU-sized as a_transfer_2+4_to_3.yaml's cpu size: plain SAC (the
  # paper's recipe) at the gru's default preset (the paper's 4 x 1024 networks need a GPU),
  # 5 seeds, 150k arm-steps on the 3-link arm and 60k of fine-tuning or from-scratch training on
  # the 4-link arm, evaluated every 5k steps there for the curves. About 75 + 2 x 30 min per seed
  # on one core of a 2-core CPU; one seed at a time: --where seed=0.
  cpu:
    args:
      preset: default
    grid:
      seed: [0, 1, 2, 3, 4]
    stages:
      pretrain: {args: {total_steps: 150000}}
      finetune: {args: {total_steps: 60000, eval_every: 5000}}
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
