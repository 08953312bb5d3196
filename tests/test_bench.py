"""`ioc dev bench` runs every step it times and prints them beside its anchor (no timing is asserted)."""

from __future__ import annotations

import json
import math
import subprocess
import sys


def test_the_bench_table_has_every_step_and_the_anchor() -> None:
    res = subprocess.run([sys.executable, "-m", "ioc", "dev", "bench", "--json"], capture_output=True, text=True,
                         timeout=900, check=False)
    assert res.returncode == 0, res.stderr
    bench = json.loads(res.stdout)
    assert bench["code"].startswith("gait-ioc ")  # what `ioc dev results` says the rows were measured on
    rows = {r["what"]: r for r in bench["rows"]}
    names = " | ".join(rows)
    for step in ("IK over", "cold solve", "warm re-solve", "Talos-legs biped cycle", "ours / Talos",
                 "reconstruction of the reference", "KKT assembly + QP"):
        assert step in names, step
    assert all(math.isfinite(r["value"]) and r["value"] >= 0 for r in rows.values())
    converged = [r["value"] for what, r in rows.items() if what.endswith("converged")]
    assert converged and all(v == 1.0 for v in converged)  # the timed solves are the converged ones
