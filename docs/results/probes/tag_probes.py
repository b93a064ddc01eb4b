"""Give the probes' copied config.json files the tags analysis.report groups by (the runs had none).

Run from the repository root: ``python docs/results/probes/tag_probes.py``."""

import json
import pathlib
import re

for cfg in sorted(pathlib.Path("docs/results/probes").glob("*/config.json")):
    name = re.sub(r"-s\d+$", "", cfg.parent.name)
    data = json.loads(cfg.read_text())
    dj = name.startswith("dj-")
    data["tags"] = {
        "experiment": "probes",
        "stage": "default-job-30min" if dj else "env4-scratch",
        "condition": name.removeprefix("dj-"),
        "target": "env4",
    }
    cfg.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
