//! Runs the model stages of a pipeline — vehicle → occupant → injury — through the pipeline
//! runner (caching, atomic writes, manifest), without the ingest stage, and prints each
//! stage's time. For branches or machines without the CDS ingest:
//!
//! `cargo run --example model_stages -- pipelines/baseline.toml /tmp/injury-run`

use fsm::pipeline::{self, Pipeline, Run, RunOptions};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let pipeline_file = args
        .next()
        .ok_or_else(|| anyhow::anyhow!("usage: model_stages <pipeline.toml> <out dir>"))?;
    let out = PathBuf::from(
        args.next()
            .ok_or_else(|| anyhow::anyhow!("usage: model_stages <pipeline.toml> <out dir>"))?,
    );
    let p = Pipeline::load(&pipeline_file)?;
    let mut run = Run::open_in(&p, out, RunOptions::default())?;
    let mut reports = vec![pipeline::run_vehicle(&mut run, &p)?];
    reports.push(pipeline::run_occupant(&mut run, &p)?);
    reports.push(pipeline::run_injury(&mut run, &p)?);
    reports.extend(run.finish()?);
    for r in &reports {
        println!("{:10} {:7} {:8.1} s", r.stage, r.status, r.seconds);
    }
    Ok(())
}
