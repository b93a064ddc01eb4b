# Paper Sec. V-A, Fig. 3: train Rec-SAC on the 2-link and 4-link arms together, test zero-shot on
# the 3-link arm (41 %), then fine-tune on it; compare with training the 3-link arm from scratch and
# with starting from an agent trained on the 4-link arm only (21.5 % zero-shot).
# Arms: the paper's 2-link arm is not in its table; we use '1-1' (two links of L). 4 links: env1;
# 3 links: env4 (all links L).
# Chosen (the paper gives no step counts): 1M arm-steps of pretraining, 500k of fine-tuning,
# evaluation every 10k steps on 50 episodes. The final test on 200 episodes and 10 seeds as in
# the paper.
experiment: a_transfer_2+4_to_3
description: train on 2+4 links, zero-shot and fine-tune on 3 links vs from scratch and vs 4-only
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
      eval_envs: ["1-1", env1, env4]      # the training arms and the zero-shot target
    variants:
      - name: train-2+4
        args: {envs: ["1-1", env1]}
      - name: train-4
        args: {envs: [env1]}
  - name: finetune
    tags: {target: env4}
    args:
      envs: [env4]
      eval_envs: [env4]
      total_steps: 500000
    variants:
      - name: scratch
      - name: pretrained-2+4
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-2+4}}
        args: {finetune: full}
      - name: pretrained-4
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-4}}
        args: {finetune: full}
sizes:
  full: {}
  # The committed example of docs/results/ (sized for a 2-core CPU with 2 workers, about 70 min):
  # gru and mlp at their CPU-sized default presets, 3 seeds instead of 10, 24k arm-steps of
  # pretraining instead of 1M and 12k of fine-tuning instead of 500k, evaluation every 2.5k steps.
  example:
    args:
      preset: default
      eval_every: 2500
    grid:
      backbone: [gru, mlp]
      seed: [0, 1, 2]
    stages:
      pretrain: {args: {total_steps: 24000}}
      finetune: {args: {total_steps: 12000}}
  # CPU-sized, one core per run, resumable across sessions: gru at its default preset (LayerNorm
  # critics: morph's rows; the paper's 4 x 1024 networks need a GPU), 5 seeds, 150k arm-steps of
  # pretraining (the default job's 2+4-link agent was still learning its own arms at 100k), 60k of
  # fine-tuning; evaluations every 10k steps on 50 episodes, the final test on 200.
  cpu:
    args:
      preset: default
      eval_every: 10000
    grid:
      backbone: [gru]
      seed: [0, 1, 2, 3, 4]
    stages:
      pretrain: {args: {total_steps: 150000}}
      finetune: {args: {total_steps: 60000}}
  # The morph rows: the same CPU-sized experiment with the default recipe, morph2
  # (morph/recipes.py), whose default job passes the paper's 2+4 -> 3 figures by 70-80k steps;
  # 100k of pretraining and 40k of fine-tuning (about 27 and 10 min for the gru on one core of a
  # 2-core CPU; the mlp takes about 0.7x that, the transformer 1.5x, the gnn 2.3x). Every backbone
  # at its default preset: the gru's rows are the paper experiment's morph rows (5 seeds), the
  # others the backbone comparison's 2+4 -> 3 cell (3 seeds: --where seed=0 --where seed=1 ...).
  cpu-morph:
    args:
      preset: default
      recipe: morph2
      eval_every: 10000
    grid:
      backbone: [gru, mlp, gnn, transformer]
      seed: [0, 1, 2, 3, 4]
    stages:
      pretrain: {args: {total_steps: 100000}}
      finetune: {args: {total_steps: 40000}}
  # The backbone comparison's 2+4 -> 3 cell at matched parameters: cpu-morph with the gnn and
  # the transformer resized as in baselines/f_learning_env4.yaml's morph-matched-* (each network
  # within 20 % of the gru's, tests/sweep/test_sweep_spec.py checks it), 3 seeds. Zero-shot first:
  # --where condition=train-2+4; the fine-tunes from them with --where condition=pretrained-2+4.
  # About 90 min per gnn pretraining on one core of a 2-core CPU, beside one other training.
  cpu-morph-matched-gnn:
    args:
      preset: default
      recipe: morph2
      eval_every: 10000
      set: {backbone.hidden: 60, backbone.shared_rounds: false}
    grid: {backbone: [gnn], seed: [0, 1, 2]}
    stages:
      pretrain: {args: {total_steps: 100000}}
      finetune: {args: {total_steps: 40000}}
  cpu-morph-matched-transformer:
    args:
      preset: default
      recipe: morph2
      eval_every: 10000
      set: {backbone.layers: 2, backbone.d_model: 72, backbone.ff: 144}
    grid: {backbone: [transformer], seed: [0, 1, 2]}
    stages:
      pretrain: {args: {total_steps: 100000}}
      finetune: {args: {total_steps: 40000}}
  # cpu-morph with the networks reading tokens in units of the arm's reach (sac.token_units,
  # morph/sac/units.py), which makes the randomised agent blind to scale: does it also keep the
  # zero-shot transfer from 2 and 4 links of L to 3, whose links are a different fraction of the
  # reach (1/2 and 1/4 against 1/3)? Both stages read reach units.
  cpu-morph-reach:
    args:
      preset: default
      recipe: morph2
      eval_every: 10000
      set: {sac.token_units: reach}
    grid:
      backbone: [gru]
      seed: [0, 1, 2]
    stages:
      pretrain: {args: {total_steps: 100000}}
      finetune: {args: {total_steps: 40000}}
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
