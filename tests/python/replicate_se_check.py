"""CI check on a real run: the survey-design replicate SEs of the field's MAIS 3+ shares
(uncertainty.parquet) against the linearised SEs of validation.parquet, and the replicate
estimates against the tables' own values.

usage: python3 tests/python/replicate_se_check.py RUN_DIR

Fails when a headline group's two SEs differ by more than 10% (the issue's bound; with 200
replicates an SE carries about 5% Monte Carlo error, so a small group may stray: those are
printed, not gated), or when an estimate differs from its table's value.
"""
import sys

import pyarrow.parquet as pq

HEADLINE = [("all", "all", "all"), ("single", "all", "all"), ("headon", "all", "all"),
            ("all", "car", "all"), ("all", "ltv", "all")]

run = sys.argv[1]
u = pq.read_table(f"{run}/uncertainty.parquet").to_pandas()
v = pq.read_table(f"{run}/validation.parquet").to_pandas()
h = pq.read_table(f"{run}/harm.parquet").to_pandas()
reps = int(u["replicates"].max())

lin = v[(v["sample"] == "all") & (v["mais"] == 3)][["mode", "vehicle", "partner", "field_at_least_se"]]
rep = u[(u["table"] == "validation") & (u["measure"] == "field_at_least")
        & (u["sample"] == "all") & (u["mais"] == 3)][["mode", "vehicle", "partner", "se"]]
j = lin.merge(rep, on=["mode", "vehicle", "partner"])
j["ratio"] = j["se"] / j["field_at_least_se"]
print(f"field MAIS 3+ share SE, {reps} replicates against linearised:")
bad = []
for r in j.itertuples():
    key = (r.mode, r.vehicle, r.partner)
    flag = "" if abs(r.ratio - 1) <= 0.10 else "  (more than 10% apart)"
    print(f"  {'/'.join(key):22s} linearised {r.field_at_least_se:.6f} replicate {r.se:.6f} ratio {r.ratio:.3f}{flag}")
    if key in HEADLINE and abs(r.ratio - 1) > 0.10:
        bad.append(key)
within = int(((j["ratio"] - 1).abs() <= 0.10).sum())
print(f"  {within} of {len(j)} groups within 10%")

he = u[(u["table"] == "harm") & (u["measure"] == "expected_occupants")]
m = he.merge(h[["mode", "vehicle", "partner", "mais", "expected_occupants"]],
             on=["mode", "vehicle", "partner", "mais"])
worst = ((m["estimate"] - m["expected_occupants"]).abs()
         / m["expected_occupants"].abs().clip(lower=1.0)).max()
print(f"harm estimates against harm.parquet: {len(m)} rows, worst relative difference {worst:.2e}")

if len(m) != len(h) or worst > 1e-9:
    sys.exit("replicate estimates do not equal the harm table's values")
if len(j) == 0:
    sys.exit("no field MAIS 3+ rows to compare")
if bad:
    sys.exit(f"headline groups whose replicate SE is more than 10% from the linearised SE: {bad}")
