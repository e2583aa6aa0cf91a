//! `fsm loyo <pipeline.toml> [--raw DIR] [--years …] [--out DIR]`: leave-one-year-out for a run
//! already in its output folder (`fsm run` first). Each accident year in turn is left out,
//! everything field-fitted is refitted on the others, and the fit is applied unchanged to the
//! year it never saw (`loyo.parquet`, the run's `loyo` stage), with the report rebuilt to show
//! it.

use super::pipeline_args::PipelineArgs;
use crate::layout;
use crate::pipeline::{self, calibration, Output};

#[derive(Debug, clap::Args)]
pub(crate) struct LoyoArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
}

pub fn run(args: LoyoArgs) -> anyhow::Result<()> {
    let (p, mut run) = args.pipeline.open_after_run(&[
        layout::OCCUPANTS,
        layout::HARM_VECTORS,
        layout::PULSE_FEATURES,
    ])?;
    let out = p.output_dir();
    let dir = run.out_dir().to_path_buf();
    let inputs: Vec<_> = [
        layout::OCCUPANTS,
        layout::HARM_VECTORS,
        layout::PULSE_FEATURES,
    ]
    .iter()
    .map(|f| dir.join(f))
    .collect();
    let settings = (
        p.years.to_string(),
        (&p.grid, &p.vehicle, &p.stats, &p.validation),
        (&p.harm.field_calibration, &p.subset),
    );
    run.stage("loyo", &inputs, &settings, |bar| {
        let table = calibration::loyo(&p, &dir, bar)?;
        Ok(vec![(layout::LOYO.into(), Output::Table(table))])
    })?;
    pipeline::finish_with_report(run, &p)?;
    let table = crate::table::read_parquet(out.join(layout::LOYO))?;
    print_summary(&table)?;
    outln!("wrote {}", out.join(layout::LOYO).display())?;
    Ok(())
}

/// One line per held-out year: MAIS levels and band × belt MAIS 3+ cells (100+ rows) inside.
fn print_summary(t: &polars::prelude::DataFrame) -> anyhow::Result<()> {
    for s in crate::report::loyo::fold_summaries(t)? {
        outln!(
            "held out {}: MAIS levels inside {}/{}; MAIS 3+ band × belt cells (100+ rows) inside {}/{}; unbelted/belted MAIS 3+ {:.2}× (field {:.2}×)",
            s.held_out,
            s.levels_inside,
            s.levels,
            s.cells_inside,
            s.cells,
            s.model_ratio,
            s.field_ratio
        )?;
    }
    Ok(())
}
