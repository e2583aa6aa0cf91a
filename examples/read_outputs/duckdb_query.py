"""A run's tables with DuckDB (pip install duckdb): harm by group, the column metadata, scenarios."""
import sys

import duckdb

run = sys.argv[1] if len(sys.argv) > 1 else "derived/baseline"
harm = f"{run}/harm.parquet"

# The finest groups (is_rollup = false) add up to the whole environment, no double counting.
print(duckdb.sql(f"""
    SELECT mode, vehicle, partner,
           sum(expected_occupants) FILTER (WHERE mais >= 3) AS mais3plus,
           sum(expected_deaths) AS deaths,
           sum(harm_fatal_equivalents) AS fatal_equivalents
    FROM '{harm}' WHERE NOT is_rollup GROUP BY ALL ORDER BY ALL
"""))
finest, total = duckdb.sql(f"""
    SELECT sum(expected_occupants) FILTER (WHERE NOT is_rollup),
           sum(expected_occupants) FILTER (WHERE grouping = 'total')
    FROM '{harm}'
""").fetchall()[0]
assert abs(finest - total) <= 1e-9 * total, (finest, total)

# Every column's type, unit and meaning travel in the file's key-value metadata.
print(duckdb.sql(f"""
    SELECT decode(key) AS key, decode(value) AS value
    FROM parquet_kv_metadata('{harm}')
    WHERE decode(key) LIKE 'fsm:column:%' ORDER BY key
"""))

# The run and its scenarios in one query: the scenario column says which row is which.
print(duckdb.sql(f"""
    SELECT scenario, sum(expected_occupants) AS mais3plus
    FROM read_parquet(['{harm}', '{run}/scenarios/*/harm.parquet'])
    WHERE grouping = 'total' AND mais >= 3 GROUP BY scenario ORDER BY scenario
"""))
