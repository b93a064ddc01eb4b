# The morph2 rows of g_time_to_result.yaml alone: the same experiment, stages and run ids (a run
# is identified by its resolved arguments), without the other variants. For a machine that
# has time for one recipe: `python -m morph.sweep baselines/g_time_to_result_morph2.yaml
# --workers 1` (one training per core, as the protocol asks); the full YAML later finds these
# runs done.
extends: g_time_to_result.yaml
stages:
  - name: env4-scratch
    variants:
      - name: morph2
        args: {recipe: morph2}
  - name: default-job-30min
    variants:
      - name: morph2
        args: {recipe: morph2}
