//! The integration tests, one binary: each module is one area of the product (the file of the
//! same name beside this one). One binary links Polars once instead of once per file, which
//! keeps a clean `cargo test` build within a few GB of disk and saves a link per file.
//!
//! Run one area with `cargo test --test integration <module>::`, e.g. `dictionary::`.

mod common;
mod harm_fixture;

mod architecture;
mod bad_inputs;
mod cds_codebook;
mod cds_inputs;
mod cds_real;
mod cds_synth;
mod cli_outputs;
mod determinism;
mod dictionary;
mod docs;
mod exit_codes;
mod field_calibration;
mod harm;
mod injury_cli;
mod injury_metrics;
mod malformed_inputs;
mod occupant_cache;
mod occupant_cli;
mod occupant_plausibility;
mod occupant_stage;
mod optimise;
mod reading_examples;
mod report;
mod run_kill;
mod run_lock;
mod run_manifest;
mod sas_ingest;
mod sas_read;
mod stats;
mod stats_real;
mod uncertainty;
mod vehicle_calibration;
mod vehicle_extract;
mod vehicle_filter;
mod vehicle_pipeline;
mod vehicle_sim;
mod vehicle_sweep;
mod whatif_browser;
