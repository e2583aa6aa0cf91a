# The field tables' design-based SEs against R survey (Debian: apt-get install r-cran-survey).
#
# Reads a run's tables as CSV (`fsm export <pipeline.toml> --csv --to DIR`): occupants.csv (one
# row per in-scope occupant: year, psu, stratif, ratwgt, mode, vehicle, partner, mais),
# field_design.csv (the design fsm used, per sample) and field_mais.csv. For every sample and
# every group of field_mais it rebuilds the design fsm documents (docs/models.md, "Design-based
# intervals") with svydesign and compares svymean's estimate and SE of the MAIS 3+ share with
# field_mais's at_least_share / at_least_se (mais = 3). Exits non-zero on a relative difference
# above 1e-6, or when R's design has other strata, clusters or degrees of freedom than
# field_design.
#
#   design: ids = ~cluster, cluster = (year, PSU); strata = ~stratum, stratum = year × STRATIF
#           (rows of unknown STRATIF: their year's "unknown" stratum), nest = TRUE; weights RATWGT
#   domain: the design is the sample's in-scope occupants; MAIS known (0-6) and the group are a
#           domain of it (subset()), so clusters without a known MAIS still count, as zeros.
suppressPackageStartupMessages(library(survey))

args <- commandArgs(trailingOnly = TRUE)
dir <- if (length(args) > 0) args[1] else "derived/baseline/csv"
tolerance <- 1e-6

read <- function(name) read.csv(file.path(dir, name), stringsAsFactors = FALSE, na.strings = "")
occ <- read("occupants.csv")
fm <- read("field_mais.csv")
fd <- read("field_design.csv")

# "2004,2006-2008" -> 2004 2006 2007 2008
years_of <- function(text) {
  unlist(lapply(strsplit(text, ",")[[1]], function(part) {
    ends <- as.integer(strsplit(part, "-")[[1]])
    seq(ends[1], ends[length(ends)])
  }))
}

failures <- 0
fail <- function(...) {
  cat("FAIL:", ..., "\n")
  failures <<- failures + 1
}
relative <- function(a, b) abs(a - b) / max(abs(b), .Machine$double.xmin)

for (i in seq_len(nrow(fd))) {
  design <- fd[i, ]
  d <- occ[occ$year %in% years_of(design$years), ]
  d$known <- !is.na(d$mais) & d$mais <= 6
  d$mais3 <- as.numeric(d$known & d$mais >= 3)
  d$cluster <- paste(d$year, d$psu)
  options(survey.lonely.psu = design$lonely_psu)
  if (design$variance_strata == "year_stratif") {
    d$stratum <- paste(d$year, ifelse(is.na(d$stratif), "unknown", d$stratif))
    des <- svydesign(ids = ~cluster, strata = ~stratum, weights = ~ratwgt, data = d, nest = TRUE)
  } else if (design$variance_strata == "none") {
    des <- svydesign(ids = ~cluster, weights = ~ratwgt, data = d)
  } else {
    stop("unknown variance_strata ", design$variance_strata)
  }
  strata <- length(unique(des$strata[, 1]))
  clusters <- length(unique(des$cluster[, 1]))
  cat(sprintf("sample %s (%s): %s, %d strata, %d clusters, degf %d\n", design$sample,
              design$years, design$variance_strata, strata, clusters, degf(des)))
  if (strata != design$strata || clusters != design$clusters || degf(des) != design$df) {
    fail(sprintf("sample %s: R's design has %d strata, %d clusters, degf %d; field_design %d, %d, %d",
                 design$sample, strata, clusters, degf(des), design$strata, design$clusters,
                 design$df))
  }
  rows <- fm[fm$sample == design$sample & fm$mais == 3, ]
  for (j in seq_len(nrow(rows))) {
    g <- rows[j, ]
    member <- d$known &
      (g$mode == "all" | d$mode == g$mode) &
      (g$vehicle == "all" | d$vehicle == g$vehicle) &
      (g$partner == "all" | d$partner == g$partner)
    if (!any(member)) next
    m <- svymean(~mais3, subset(des, member))
    est <- unname(coef(m))
    se <- unname(SE(m))[1]
    de <- relative(g$at_least_share, est)
    ds <- relative(g$at_least_se, se)
    cat(sprintf("  %-6s %-3s %-3s MAIS 3+ %.6f  SE fsm %.8f  R %.8f  rel. diff %.1e\n",
                g$mode, g$vehicle, g$partner, est, g$at_least_se, se, max(de, ds)))
    if (!(de <= tolerance && ds <= tolerance)) {
      fail(sprintf("sample %s group %s/%s/%s: fsm %.10g (SE %.10g), R %.10g (SE %.10g)",
                   design$sample, g$mode, g$vehicle, g$partner, g$at_least_share,
                   g$at_least_se, est, se))
    }
  }
}
if (failures > 0) {
  cat(failures, "comparison(s) differ from R survey by more than", tolerance, "\n")
  quit(status = 1)
}
cat("every field_mais MAIS 3+ share and SE agrees with R survey within", tolerance, "\n")
