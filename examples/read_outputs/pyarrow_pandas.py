"""A run's tables with pyarrow and pandas (pip install pyarrow pandas): verdicts, metadata, joins."""
import json
import sys

import pyarrow.parquet as pq

run = sys.argv[1] if len(sys.argv) > 1 else "derived/baseline"

# The verdicts and headline figures.
with open(f"{run}/summary.json") as f:
    summary = json.load(f)
print("verdict:", summary["verdict"], "| required criteria failed:", summary["required_failed"])

# Column documentation from the file itself (file-level key-value metadata).
meta = pq.read_metadata(f"{run}/validation.parquet").metadata
doc = json.loads(meta[b"fsm:column:at_least_in_interval"])
print("at_least_in_interval:", doc["type"], "-", doc["description"])

# AIS 3+ by group: the model against the field's 95% interval.
df = pq.read_table(f"{run}/validation.parquet").to_pandas()
ais3 = df[(df["sample"] == "all") & (df["mais"] == 3)]
print(ais3[["mode", "vehicle", "partner", "model_at_least", "at_least_ci_lo",
            "at_least_ci_hi", "at_least_in_interval"]].to_string(index=False))

# case_id is int64 in every table: joins need no casts.
cases = pq.read_table(f"{run}/harm_cases.parquet").to_pandas()
weights = pq.read_table(f"{run}/case_weights.parquet").to_pandas()
joined = cases.merge(weights[["case_id", "delta_v_kph"]], on="case_id", validate="one_to_one")
assert len(joined) == len(cases) and str(cases["case_id"].dtype) == "int64"
serious = (joined["annual_occupants"] * joined[["s3", "s4", "s5", "s6"]].sum(axis=1)).sum()
print(f"MAIS 3+ a year, summed over cases: {serious:,.0f}")
