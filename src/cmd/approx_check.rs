//! `fsm approx-check <pipeline.toml> [--raw DIR] [--years …] [--out DIR]`: the approximating
//! functions of a run already in its output folder (`fsm run` first) held against the
//! surrogate on the grid's own crash pulses — every crash of the sweep, every configuration of
//! its vehicle class (`approx_check.parquet`, the run's `approx_check` stage); prints each
//! target's error beside the fits' leave-one-out error, and rebuilds the report to show it.

use super::pipeline_args::PipelineArgs;
use crate::layout;
use crate::pipeline::{self, Output, PipelineError};

#[derive(Debug, clap::Args)]
pub(crate) struct ApproxCheckArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
}

pub fn run(args: ApproxCheckArgs) -> anyhow::Result<()> {
    let needed = [layout::PULSES, layout::PULSE_FEATURES, layout::APPROX_FITS];
    let (p, mut run) = args.pipeline.open_after_run(&needed)?;
    let out = p.output_dir();
    let dir = run.out_dir().to_path_buf();
    let mut inputs: Vec<_> = needed.iter().map(|f| dir.join(f)).collect();
    inputs.extend(p.occupant.surrogate.as_ref().map(|f| p.resolve(f)));
    let settings = (&p.occupant, &p.grid);
    run.stage("approx_check", &inputs, &settings, |bar| {
        let read = |f: &str| crate::table::read_parquet(dir.join(f));
        let fits_path = dir.join(layout::APPROX_FITS);
        let fns =
            crate::occupant::ApproxFunctions::from_table(&read(layout::APPROX_FITS)?, &fits_path)?;
        let table = crate::occupant::check::grid_check(
            &p.occupant,
            &p.grid,
            &read(layout::PULSES)?,
            &read(layout::PULSE_FEATURES)?,
            &fns,
            &p.base_dir,
            bar,
        )
        .map_err(|e| PipelineError::in_stage("approx_check", e))?;
        let figures = crate::occupant::figures::check_figures(
            &table,
            std::path::Path::new(layout::APPROX_CHECK),
        )
        .map_err(|e| PipelineError::in_stage("approx_check", e))?;
        let mut out = vec![(layout::APPROX_CHECK.into(), Output::Table(table))];
        out.extend(
            figures
                .into_iter()
                .map(|(name, svg)| (name, Output::File(svg.into_bytes()))),
        );
        Ok(out)
    })?;
    pipeline::finish_with_report(run, &p)?;
    let path = out.join(layout::APPROX_CHECK);
    let table = crate::table::read_parquet(&path)?;
    let summary = crate::occupant::check::summarise(&table, &path)?;
    let fits_path = out.join(layout::APPROX_FITS);
    let loo = crate::occupant::check::loo_rmse_pooled(
        &crate::table::read_parquet(&fits_path)?,
        &fits_path,
    )?;
    outln!(
        "{:>12} {:>6} {:>12} {:>9} {:>9} {:>9} {:>13}",
        "target",
        "n",
        "median |e|",
        "p95 |e|",
        "rms",
        "mean e",
        "pooled LOO rms"
    )?;
    for s in &summary {
        let l = loo
            .get(&s.target)
            .map_or_else(|| "-".to_string(), |v| format!("{v:.3}"));
        outln!(
            "{:>12} {:>6} {:>12.3} {:>9.3} {:>9.3} {:>+9.3} {:>13}",
            s.target,
            s.n,
            s.median_abs,
            s.p95_abs,
            s.rms,
            s.bias,
            l
        )?;
    }
    outln!("wrote {}", path.display())?;
    Ok(())
}
