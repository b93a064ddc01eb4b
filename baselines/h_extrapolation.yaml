# Beyond the paper: does a morphology-agnostic agent extrapolate? One agent per backbone is trained
# with domain randomisation over 2-4 links with lengths uniform in [0.5, 1.5] L (no joint noise,
# so that only the geometry varies), then tested, without further training, on
#   - arms inside the training distribution: 2, 3 and 4 links of L (1-1, env4, env1) and env5;
#   - more links than it ever saw: 5 and 6 links of L, and 5 links of 0.8 L (the reach of the
#     4-link arm spread over one link more);
#   - link lengths outside the training range: two links of 2 L, three of 0.25 L, and one arm
#     mixing both (2-0.25-1).
# The networks are built for 6 links (n_max from the test arms), so the mlp has padded input slots
# that training never fills: what it does on 5-6 links is the padding baseline's answer.
# Test arm names are the spec strings (morph/morphology.py); the report groups them by condition.
experiment: h_extrapolation
description: train on random 2-4 link arms, test on 5-6 links and on lengths outside training
program: morph.train
resources: {cpus: 1, gpus: 0}
args:
  preset: default
  recipe: morph2             # the default recipe (morph/recipes.py): not a reproduction row
  envs: ["random:n=2-4:len=0.5-1.5:noise=0"]
  eval_envs: ["1-1", env4, env1, env5, "1-1-1-1-1", "1-1-1-1-1-1", "0.8-0.8-0.8-0.8-0.8",
              "2-2", "0.25-0.25-0.25", "2-0.25-1"]
  eval_every: 25000
  eval_episodes: 50          # periodic evaluations (curves)
  final_eval_episodes: 200   # the final test, as in the paper's tables
  no_progress: true
grid:
  backbone: [gru, mlp, gnn, transformer]
  seed: [0, 1, 2, 3, 4]
stages:
  - name: train
    variants:
      - name: random-2-4
        args: {total_steps: 300000}
sizes:
  full: {}
  # CPU-sized, one core per run: 3 seeds, 100k arm-steps (the default job's 2+4-link agent passes
  # the paper's figures by 70-80k); about 30 min (gru) to 70 min (gnn) per run on one core of a
  # 2-core CPU.
  morph:
    grid: {seed: [0, 1, 2]}
    stages: {train: {args: {total_steps: 100000}}}
  # The gnn whose rounds span each arm (backbone.rounds=auto: n - 1 rounds for n links, the
  # same weights), against the default preset's fixed 3 rounds, which cannot carry a link's
  # state across the 5- and 6-link test arms. The same runs as size morph otherwise (the analysis
  # keeps them apart by their networks). On the sparse graph (the same function as the default
  # preset's dense one): with networks for 6 links, the dense graph runs 5 rounds over 6 slots
  # for arms of 2-4 links, 1.5x the sparse graph's update time (docs/benchmarks.md, round 6);
  # the sparse graph runs the longest arm's 3 rounds over real links only, about 55 min per run
  # on one core of the 2-core build machine.
  morph-gnn-auto-rounds:
    args:
      set: {backbone.rounds: auto, backbone.graph: sparse}
    grid: {backbone: [gnn], seed: [0, 1, 2]}
    stages: {train: {args: {total_steps: 100000}}}
  # The gru reading its tokens in units of the arm's reach (sac.token_units, morph/sac/units.py):
  # the randomised agent of baselines/d with it reads 94-100 % on 2-2, 0.25-0.25-0.25 and five
  # links, where the one reading metres fails on the short arm (docs/results/randomisation).
  morph-reach:
    args:
      set: {sac.token_units: reach}
    grid: {backbone: [gru], seed: [0, 1, 2]}
    stages: {train: {args: {total_steps: 100000}}}
  # The extrapolation cell at matched parameters: size morph with the gnn and the transformer
  # resized as in baselines/f_learning_env4.yaml's morph-matched-* (each network within 20 % of
  # the gru's; neither count depends on the number of slots), 3 seeds.
  morph-matched-gnn:
    args:
      set: {backbone.hidden: 60, backbone.shared_rounds: false}
    grid: {backbone: [gnn], seed: [0, 1, 2]}
    stages: {train: {args: {total_steps: 100000}}}
  morph-matched-transformer:
    args:
      set: {backbone.layers: 2, backbone.d_model: 72, backbone.ff: 144}
    grid: {backbone: [transformer], seed: [0, 1, 2]}
    stages: {train: {args: {total_steps: 100000}}}
  smoke:
    args:
      preset: tiny
      eval_every: 100
      eval_episodes: 2
      final_eval_episodes: 2
      set: {sac.learning_starts: 100}
    grid:
      backbone: [gru, mlp]
      seed: [0]
    stages: {train: {args: {total_steps: 300}}}
