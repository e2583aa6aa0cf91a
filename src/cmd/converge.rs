//! `fsm converge <pipeline.toml> [--raw DIR] [--years …] [--out DIR] [--speeds 7,10,14,20]`: the
//! speed-grid convergence table of a run already in its output folder (`fsm run` first):
//! harm totals with the run's own speed grid and with evenly spaced grids of each size, as the
//! run's `convergence` stage (`convergence.parquet`), with the report rebuilt to show it.

use super::pipeline_args::PipelineArgs;
use crate::layout;
use crate::pipeline::{self, convergence, Output};

#[derive(Debug, clap::Args)]
pub(crate) struct ConvergeArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
    /// Numbers of speeds of the evenly spaced grids.
    #[arg(long, value_delimiter = ',', default_value = "7,10,14,20")]
    pub(crate) speeds: Vec<usize>,
}

pub fn run(args: ConvergeArgs) -> anyhow::Result<()> {
    if let Some(n) = args.speeds.iter().find(|n| !(2..=60).contains(*n)) {
        return Err(super::BadInput::Argument(format!(
            "--speeds: {n} is not a number of speeds from 2 to 60"
        ))
        .into());
    }
    let (p, mut run) = args
        .pipeline
        .open_after_run(&[layout::OCCUPANTS, layout::APPROX_FITS])?;
    let out = p.output_dir();
    let dir = run.out_dir().to_path_buf();
    let inputs = vec![dir.join(layout::OCCUPANTS), dir.join(layout::APPROX_FITS)];
    let settings = (
        &args.speeds,
        (&p.grid, &p.vehicle, &p.stats, &p.validation),
        (&p.injury, &p.harm.field_calibration),
    );
    run.stage("convergence", &inputs, &settings, |bar| {
        let table = convergence::convergence(&p, &dir, &args.speeds, bar)?;
        Ok(vec![(layout::CONVERGENCE.into(), Output::Table(table))])
    })?;
    pipeline::finish_with_report(run, &p)?;
    let table = crate::table::read_parquet(out.join(layout::CONVERGENCE))?;
    let grid = table.column("grid")?.str()?.clone();
    let n = table.column("n_speeds")?.i32()?.clone();
    let mais = table.column("mais")?.i32()?.clone();
    let occ = table.column("expected_occupants")?.f64()?.clone();
    let ge = table.column("at_least_share")?.f64()?.clone();
    outln!(
        "{:>10} {:>3} {:>4} {:>14} {:>10}",
        "grid",
        "n",
        "MAIS",
        "occupants/yr",
        "≥ level"
    )?;
    for i in 0..table.height() {
        outln!(
            "{:>10} {:>3} {:>4} {:>14.0} {:>9.3}%",
            grid.get(i).unwrap_or_default(),
            n.get(i).unwrap_or_default(),
            mais.get(i).unwrap_or_default(),
            occ.get(i).unwrap_or_default(),
            100.0 * ge.get(i).unwrap_or_default()
        )?;
    }
    outln!("wrote {}", out.join(layout::CONVERGENCE).display())?;
    Ok(())
}
