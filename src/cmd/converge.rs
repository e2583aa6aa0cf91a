//! `fsm converge <pipeline.toml> [--raw DIR] [--years …] [--out DIR] [--speeds 7,10,14,20]`: the
//! speed-grid convergence table of a run already in its output folder (`fsm run` first):
//! harm totals with the run's own speed grid and with evenly spaced grids of each size, written
//! to `convergence.parquet` there (the report shows it; rerun `fsm report` after).

use super::pipeline_args::PipelineArgs;
use crate::pipeline::{convergence, files};

#[derive(Debug, clap::Args)]
pub struct ConvergeArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Numbers of speeds of the evenly spaced grids.
    #[arg(long, value_delimiter = ',', default_value = "7,10,14,20")]
    pub speeds: Vec<usize>,
}

pub fn run(args: ConvergeArgs) -> anyhow::Result<()> {
    let p = args.pipeline.load()?;
    if let Some(n) = args.speeds.iter().find(|n| !(2..=60).contains(*n)) {
        anyhow::bail!("--speeds: {n} is not a number of speeds from 2 to 60");
    }
    let out = p.output_dir();
    for f in [files::OCCUPANTS, files::APPROX_FITS] {
        if !out.join(f).is_file() {
            anyhow::bail!(
                "{} has no {f}: run `fsm run {}` with the same --raw/--years/--out first",
                out.display(),
                args.pipeline.pipeline.display()
            );
        }
    }
    let bar = indicatif::ProgressBar::hidden();
    let mut table = convergence::convergence(&p, &out, &args.speeds, &bar)?;
    let path = out.join(files::CONVERGENCE);
    crate::table::write_parquet(&path, &mut table)?;
    let grid = table.column("grid")?.str()?.clone();
    let n = table.column("n_speeds")?.i32()?.clone();
    let mais = table.column("mais")?.i32()?.clone();
    let occ = table.column("expected_occupants")?.f64()?.clone();
    let ge = table.column("at_least_share")?.f64()?.clone();
    println!(
        "{:>10} {:>3} {:>4} {:>14} {:>10}",
        "grid", "n", "MAIS", "occupants/yr", "≥ level"
    );
    for i in 0..table.height() {
        println!(
            "{:>10} {:>3} {:>4} {:>14.0} {:>9.3}%",
            grid.get(i).unwrap_or_default(),
            n.get(i).unwrap_or_default(),
            mais.get(i).unwrap_or_default(),
            occ.get(i).unwrap_or_default(),
            100.0 * ge.get(i).unwrap_or_default()
        );
    }
    println!("wrote {}", path.display());
    Ok(())
}
