# The backbone ablation: experiments (a)-(d) for every registered backbone. Each included
# experiment keeps its own name and directory (ROOT/a_transfer_2+4_to_3/...), so its gru runs are
# the very runs a sweep of that YAML alone makes (same hash: done once). Sizes come from the
# included files (--size smoke|full).
experiment: e_backbones
description: (a)-(d) for gru, mlp, gnn and transformer backbones
include:
  - a_transfer_2+4_to_3.yaml
  - b_transfer_3_to_4.yaml
  - c_sample_complexity.yaml
  - d_domain_randomisation.yaml
grid:
  backbone: [gru, mlp, gnn, transformer]
