//! `fsm curves <pipeline.toml> [--raw DIR] [--years …] [--out DIR]`: compare the chest
//! risk-curve sets out of sample for a run already in its output folder (`fsm run` first, on
//! years spanning the pipeline's fit and check years). Each set (with and without the age
//! tolerance) gets its own field calibration fitted on the fit years and is judged on the fit
//! and the check years (`curve_sets.parquet`, the run's `curve_sets` stage); the report is
//! rebuilt to show it.

use super::pipeline_args::PipelineArgs;
use crate::layout;
use crate::pipeline::{self, calibration, Output};

#[derive(Debug, clap::Args)]
pub(crate) struct CurvesArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
}

pub fn run(args: CurvesArgs) -> anyhow::Result<()> {
    let needed = [
        layout::OCCUPANTS,
        layout::OCCUPANT_RESPONSE,
        layout::PULSE_FEATURES,
    ];
    let (p, mut run) = args.pipeline.open_after_run(&needed)?;
    let out = p.output_dir();
    let dir = run.out_dir().to_path_buf();
    let inputs: Vec<_> = needed.iter().map(|f| dir.join(f)).collect();
    let settings = (
        p.years.to_string(),
        (&p.grid, &p.vehicle, &p.stats, &p.validation),
        (&p.injury, &p.subset),
    );
    run.stage("curve_sets", &inputs, &settings, |bar| {
        let table = calibration::curve_sets(&p, &dir, bar)?;
        Ok(vec![(layout::CURVE_SETS.into(), Output::Table(table))])
    })?;
    pipeline::finish_with_report(run, &p)?;
    let t = crate::table::read_parquet(out.join(layout::CURVE_SETS))?;
    let s = |c: &str| -> anyhow::Result<Vec<String>> { Ok(crate::report::frame::strs(&t, c)?) };
    let f =
        |c: &str| -> anyhow::Result<Vec<Option<f64>>> { Ok(crate::report::frame::f64s(&t, c)?) };
    let (set, age, sample) = (s("cti_curves")?, s("chest_age")?, s("sample")?);
    let (li, l, ci, c, chi2) = (
        f("levels_inside")?,
        f("levels")?,
        f("cells_inside")?,
        f("cells")?,
        f("chi2_levels")?,
    );
    for i in 0..t.height() {
        outln!(
            "{:>22} age {:>5} {:>5}: MAIS levels inside {:.0}/{:.0}, MAIS 3+ cells {:.0}/{:.0}, chi2 {:.1}",
            set[i],
            age[i],
            sample[i],
            li[i].unwrap_or(0.0),
            l[i].unwrap_or(0.0),
            ci[i].unwrap_or(0.0),
            c[i].unwrap_or(0.0),
            chi2[i].unwrap_or(f64::NAN)
        )?;
    }
    outln!("wrote {}", out.join(layout::CURVE_SETS).display())?;
    Ok(())
}
