# A run's tables with R arrow (Debian: apt-get install r-cran-arrow): harm by group, metadata.
library(arrow)

args <- commandArgs(trailingOnly = TRUE)
run <- if (length(args) > 0) args[1] else "derived/baseline"

harm <- as.data.frame(read_parquet(file.path(run, "harm.parquet")))
finest <- harm[!harm$is_rollup & harm$mais >= 3, ]
print(aggregate(expected_occupants ~ mode + vehicle + partner, data = finest, FUN = sum))
total <- harm[harm$grouping == "total" & harm$mais >= 3, ]
stopifnot(abs(sum(finest$expected_occupants) - sum(total$expected_occupants)) <=
  1e-9 * sum(total$expected_occupants))

# Each column's type, unit and meaning, from the file's key-value metadata.
meta <- ParquetFileReader$create(file.path(run, "harm.parquet"))$GetSchema()$metadata
print(meta[["fsm:column:harm_fatal_equivalents"]])
