//! `fsm optimise <pipeline.toml> --vary ltv_stiffness=0.6..1.4 [--vary car_stiffness=…]
//! [--objective harm|ais3plus|deaths] [--grid N] [--raw DIR] [--years …] [--out DIR]`: the
//! stiffness factor(s) that minimise the crash environment's harm, each evaluated design
//! re-simulated (`pipeline::optimise`); prints the curve, the optimum and its Table-2 change
//! against the baseline.

use std::time::Instant;

use super::pipeline_args::PipelineArgs;
use crate::pipeline::optimise::{self, ObjectiveKind, OptimiseOutcome, OptimiseSettings, Vary};

/// `--objective`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum ObjectiveArg {
    /// Weighted harm: expected occupants weighted by the harm weights table (fatal equivalents).
    Harm,
    /// Expected MAIS 3+ occupants a year.
    #[value(name = "ais3plus")]
    Ais3Plus,
    /// Expected deaths a year.
    Deaths,
}

impl From<ObjectiveArg> for ObjectiveKind {
    fn from(a: ObjectiveArg) -> Self {
        match a {
            ObjectiveArg::Harm => ObjectiveKind::Harm,
            ObjectiveArg::Ais3Plus => ObjectiveKind::Ais3Plus,
            ObjectiveArg::Deaths => ObjectiveKind::Deaths,
        }
    }
}

#[derive(Debug, clap::Args)]
pub(crate) struct OptimiseArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
    /// A factor and its range, NAME=LO..HI (ltv_stiffness, car_stiffness); once or twice.
    #[arg(long, value_name = "NAME=LO..HI", required = true)]
    pub(crate) vary: Vec<String>,
    /// What is minimised.
    #[arg(long, value_enum, default_value = "harm")]
    pub(crate) objective: ObjectiveArg,
    /// Grid points per axis (3 to 41), before the optimiser refines.
    #[arg(long, default_value_t = 9)]
    pub(crate) grid: usize,
    /// Survey-design replicates for the optimum's interval, each re-optimised (default
    /// `[uncertainty] replicates`; 0: no interval).
    #[arg(long, value_name = "N")]
    pub(crate) replicates: Option<usize>,
}

/// The flags as validated settings; a bad value is a bad input (exit 4) naming its flag.
fn settings(args: &OptimiseArgs) -> anyhow::Result<OptimiseSettings> {
    let bad =
        |flag: &str, e: optimise::OptimiseError| super::BadInput::Argument(format!("{flag}: {e}"));
    let vary: Vec<Vary> = args
        .vary
        .iter()
        .map(|v| v.parse::<Vary>().map_err(|e| bad("--vary", e)))
        .collect::<Result<_, _>>()?;
    if vary.len() > 2 {
        return Err(super::BadInput::Argument(format!(
            "--vary: given {} times; vary one or two factors",
            vary.len()
        ))
        .into());
    }
    if !optimise::GRID_RANGE.contains(&args.grid) {
        return Err(super::BadInput::Argument(format!(
            "--grid: {} points per axis; the grid takes {} to {}",
            args.grid,
            optimise::GRID_RANGE.start(),
            optimise::GRID_RANGE.end()
        ))
        .into());
    }
    Ok(
        OptimiseSettings::new(vary, args.objective.into(), args.grid)
            .map_err(|e| bad("--vary", e))?,
    )
}

pub fn run(args: OptimiseArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let s = settings(&args)?;
    let mut p = args.pipeline.load()?;
    if let Some(n) = args.replicates {
        p.set_replicates(n)?;
    }
    let opts = args.pipeline.run_options(false);
    let replicates = optimise::Replicates::Design(p.uncertainty.replicates);
    let outcome = optimise::run_optimise(&p, &s, opts, replicates)?;
    print(&outcome, &s, t0.elapsed().as_secs_f64())
}

fn print(o: &OptimiseOutcome, s: &OptimiseSettings, seconds: f64) -> anyhow::Result<()> {
    let kind = s.objective;
    let col = |name: &str| -> anyhow::Result<Vec<Option<f64>>> {
        Ok(o.table.column(name)?.f64()?.iter().collect())
    };
    let kinds: Vec<Option<String>> = o
        .table
        .column("kind")?
        .str()?
        .iter()
        .map(|k| k.map(str::to_string))
        .collect();
    let factors: Vec<Vec<Option<f64>>> = o
        .factors
        .iter()
        .map(|f| col(f))
        .collect::<anyhow::Result<_>>()?;
    let (value, own, partner) = (
        col("value")?,
        col("self_protection")?,
        col("partner_protection")?,
    );
    let num = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.3}"));
    outln!(
        "{}: {} ({}) over {}",
        kind.name(),
        kind.unit(),
        "self = own occupants, partner = the other class's occupants in crashes with it",
        o.factors.join(" × ")
    )?;
    outln!(
        "{:>9} {} {:>14} {:>14} {:>14}",
        "row",
        o.factors
            .iter()
            .map(|f| format!("{f:>14}"))
            .collect::<Vec<_>>()
            .join(" "),
        "objective",
        "self",
        "partner"
    )?;
    for i in 0..o.table.height() {
        let k = kinds[i].as_deref().unwrap_or_default();
        if k == "path" {
            continue;
        }
        outln!(
            "{k:>9} {} {:>14} {:>14} {:>14}",
            factors
                .iter()
                .map(|f| format!("{:>14}", num(f[i])))
                .collect::<Vec<_>>()
                .join(" "),
            num(value[i]),
            num(own[i]),
            num(partner[i])
        )?;
    }
    let fmt_x = |x: &[f64]| -> String {
        o.factors
            .iter()
            .zip(x)
            .map(|(f, v)| format!("{f} = {v:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let change = o.optimum_scores.objective.total - o.baseline_scores.objective.total;
    outln!(
        "optimum: {} — {} {:.3} {} (baseline {}: {:.3}; change {:+.3}, {:+.2}%)",
        fmt_x(&o.optimum),
        kind.name(),
        o.optimum_scores.objective.total,
        kind.unit(),
        fmt_x(&o.baseline),
        o.baseline_scores.objective.total,
        change,
        100.0 * change / o.baseline_scores.objective.total
    )?;
    outln!(
        "  at the optimum: {:.1} fatal equivalents, {:.1} MAIS 3+ occupants, {:.1} deaths a year \
         (baseline {:.1}, {:.1}, {:.1})",
        o.optimum_scores.harm_fatal_equivalents,
        o.optimum_scores.mais3plus_occupants,
        o.optimum_scores.expected_deaths,
        o.baseline_scores.harm_fatal_equivalents,
        o.baseline_scores.mais3plus_occupants,
        o.baseline_scores.expected_deaths
    )?;
    match &o.interval {
        Some(iv) => outln!(
            "  {:.0}% replicate interval ({} replicates): {}; objective {:.3} to {:.3}",
            100.0 * iv.confidence,
            iv.replicates,
            o.factors
                .iter()
                .zip(&iv.x)
                .map(|(f, (l, h))| format!("{f} {l:.4} to {h:.4}"))
                .collect::<Vec<_>>()
                .join(", "),
            iv.value.0,
            iv.value.1
        )?,
        None => outln!("  interval: none (no replicate case weights)")?,
    }
    outln!(
        "  {} designs evaluated ({} simulated now, {} reused); optimiser {} after {} iterations",
        o.evaluated,
        o.simulated,
        o.evaluated - o.simulated,
        if o.converged { "converged" } else { "stopped" },
        o.iterations
    )?;
    for n in &o.notes {
        outln!("  note: {n}")?;
    }
    print_change(o)?;
    outln!(
        "wrote {}, {}, {} in {} ({seconds:.1} s)",
        crate::layout::OPTIMISE,
        crate::layout::OPTIMISE_CHANGE,
        crate::layout::OPTIMISE_FIGURE,
        o.out_dir.display()
    )?;
    Ok(())
}

/// The change table as the paper's Table 2 reads: a row per MAIS level, a column per group.
fn print_change(o: &OptimiseOutcome) -> anyhow::Result<()> {
    let t = &o.change;
    let column: Vec<Option<String>> = t
        .column("column")?
        .str()?
        .iter()
        .map(|c| c.map(str::to_string))
        .collect();
    let mais: Vec<Option<i32>> = t.column("mais")?.i32()?.iter().collect();
    let change: Vec<Option<f64>> = t.column("change")?.f64()?.iter().collect();
    let groups: Vec<&str> = crate::harm::TABLE2_COLUMNS.iter().map(|c| c.0).collect();
    outln!("change at the optimum against the baseline (occupants a year, Table 2 layout):")?;
    outln!(
        "{:>5} {}",
        "MAIS",
        groups
            .iter()
            .map(|g| format!("{g:>10}"))
            .collect::<Vec<_>>()
            .join(" ")
    )?;
    for k in 0..=6 {
        let cells: Vec<String> = groups
            .iter()
            .map(|g| {
                let v = (0..t.height())
                    .find(|&i| column[i].as_deref() == Some(g) && mais[i] == Some(k))
                    .and_then(|i| change[i]);
                format!("{:>10}", v.map_or("—".into(), |x| format!("{x:+.1}")))
            })
            .collect();
        outln!("{k:>5} {}", cells.join(" "))?;
    }
    Ok(())
}
