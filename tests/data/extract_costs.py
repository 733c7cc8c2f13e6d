#!/usr/bin/env python3
"""Extract the cost records of a finished campaign cache into the fixture
`tests/data/quick-costs.json` read by `tests/cost_model.rs`.

    python3 tests/data/extract_costs.py CACHE_DIR "SOURCE TEXT" > tests/data/quick-costs.json

Every simulation and fill entry of the cache contributes its node id, kind,
inputs (rig or fill, resolved settings, material, particle model), the
parameters it ran at (`param:*` of its resolved inputs) and its recorded
cost (`meta.json` `cost`, `wall_seconds`, `created_unix`): measured data,
copied, never computed. Entries without a cost record are skipped.
"""
import glob
import json
import os
import sys

cache, source = sys.argv[1], sys.argv[2]
nodes = []
for f in sorted(glob.glob(os.path.join(cache, "objects", "*", "*", "meta.json"))):
    m = json.load(open(f))
    if m.get("kind") not in ("sim", "fill") or not m.get("cost"):
        continue
    inputs = {k: v for k, v in m["inputs"].items()
              if k in ("engine", "fill", "rig", "material", "particle", "settings")}
    params = {k[len("param:"):]: v for k, v in m.get("resolved", {}).items()
              if k.startswith("param:")}
    c = m["cost"]
    nodes.append({
        "id": m["node_id"],
        "kind": m["kind"],
        "inputs": inputs,
        "params": params,
        "cpu_seconds": c["cpu_seconds"],
        "threads": c["threads"],
        "metrics": c.get("metrics", {}),
        "wall_seconds": m.get("wall_seconds"),
        "created_unix": m.get("created_unix"),
    })
nodes.sort(key=lambda n: (n["created_unix"] or 0, n["id"]))
json.dump({"source": source, "nodes": nodes}, sys.stdout, indent=1, sort_keys=True)
print()
