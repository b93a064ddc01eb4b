# The backbone ablation: experiments (a)-(d) for every registered backbone. Each included
# experiment keeps its own name and directory (ROOT/a_transfer_2+4_to_3/...). Only gru has the
# paper's preset, so at full size every backbone uses its `default` preset (a like-for-like,
# CPU-sized comparison); analysis.report labels these models gru, mlp, ... and the paper-sized
# runs of (a)-(d) gru[paper], so the two never mix. At smoke size all use `tiny`, and the gru runs
# are the very runs of the single YAMLs (same hash: done once).
experiment: e_backbones
description: (a)-(d) for gru, mlp, gnn and transformer backbones
include:
  - a_transfer_2+4_to_3.yaml
  - b_transfer_3_to_4.yaml
  - c_sample_complexity.yaml
  - d_domain_randomisation.yaml
grid:
  backbone: [gru, mlp, gnn, transformer]
sizes:
  full:
    args: {preset: default}
  # Each experiment's own cpu-morph size (recipe morph2, each backbone at its default preset,
  # CPU-sized step counts), for every backbone: the same runs, with the same ids, as the single
  # YAMLs' cpu-morph sizes, so either command fills one root. 5 seeds; select cells and seeds
  # with --where. The backbone comparison's other two cells are f_learning_env4.yaml (size
  # morph) and h_extrapolation.yaml (size morph).
  cpu-morph: {}
  smoke: {}
