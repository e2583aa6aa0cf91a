//! Harm, scenario and report stages wired through the pipeline runner on fixture tables: outputs
//! land where the report looks, the report is self-contained, and missing tables become notes.

use crate::harm_fixture;

use fsm::pipeline::scenarios::{run_scenarios, Upstream};
use fsm::pipeline::{self, Pipeline, Run, RunOptions, StageReport};
use fsm::table::{read_parquet, write_parquet};
use harm_fixture::fixture;
use polars::prelude::*;
use std::path::Path;

fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).unwrap();
}

fn setup(dir: &Path) -> Pipeline {
    write(
        dir,
        "baseline.toml",
        "name = \"base\"\nyears = \"2005-2011\"\noutput = \"out\"\n[harm]\nscenarios = [\"belts.toml\", \"soft.toml\"]\n",
    );
    write(
        dir,
        "belts.toml",
        "base = \"baseline.toml\"\nname = \"belts-90\"\ndescription = \"Belt use 90%\"\n[harm.weights]\nbelt_rate = 0.9\n",
    );
    // A physics change (the grid) stands in for a vehicle change until the vehicle stage lands.
    write(
        dir,
        "soft.toml",
        "base = \"baseline.toml\"\nname = \"soft\"\n[grid]\nseats = [\"driver\", \"right_front\"]\nsizes = [\"f05\", \"m50\", \"m95\"]\nbelts = [\"unbelted\", \"belted\"]\n[harm.weights]\nairbag_rate = 1.0\n",
    );
    let p = Pipeline::load(dir.join("baseline.toml")).unwrap();
    let out = p.output_dir();
    std::fs::create_dir_all(&out).unwrap();
    let f = fixture(21);
    write_parquet(out.join(layout::CASE_WEIGHTS), &mut f.case_weights()).unwrap();
    write_parquet(out.join(layout::HARM_VECTORS), &mut f.harm_vectors()).unwrap();
    write_parquet(out.join(layout::FIELD_MAIS), &mut f.field_mais(3)).unwrap();
    write_parquet(out.join(layout::FIELD_DOSE), &mut f.field_dose()).unwrap();
    write_parquet(out.join(layout::CASE_BANDS), &mut f.case_bands()).unwrap();
    write_parquet(
        out.join(layout::FIELD_BELT_RATIO),
        &mut f.field_belt_ratio(),
    )
    .unwrap();
    p
}

/// Stand-ins for the statistics and physics stages: the same weights, and harm vectors with a
/// tenth of every LTV-involved case's AIS 3–6 mass moved to AIS 0.
fn upstream_stats(
    run: &mut Run,
    _: &Pipeline,
) -> Result<Vec<StageReport>, pipeline::PipelineError> {
    let f = fixture(21);
    let r = run.stage("stats", &[], &(), |_| {
        Ok(vec![
            (
                layout::CASE_WEIGHTS.into(),
                pipeline::Output::Table(f.case_weights()),
            ),
            (
                layout::FIELD_MAIS.into(),
                pipeline::Output::Table(f.field_mais(3)),
            ),
            (
                layout::FIELD_DOSE.into(),
                pipeline::Output::Table(f.field_dose()),
            ),
            (
                layout::CASE_BANDS.into(),
                pipeline::Output::Table(f.case_bands()),
            ),
            (
                layout::FIELD_BELT_RATIO.into(),
                pipeline::Output::Table(f.field_belt_ratio()),
            ),
        ])
    })?;
    Ok(vec![r])
}

fn upstream_physics(
    run: &mut Run,
    _: &Pipeline,
) -> Result<Vec<StageReport>, pipeline::PipelineError> {
    let mut f = fixture(21);
    for (c, s) in f.cases.iter().zip(f.s.iter_mut()) {
        if c.crash.vehicle.as_str() == "ltv" || c.crash.partner.as_str() == "ltv" {
            let moved: f64 = s[3..].iter().map(|x| x * 0.1).sum();
            s[3..].iter_mut().for_each(|x| *x *= 0.9);
            s[0] += moved;
        }
    }
    let r = run.stage("injury", &[], &(), |_| {
        Ok(vec![(
            layout::HARM_VECTORS.into(),
            pipeline::Output::Table(f.harm_vectors()),
        )])
    })?;
    Ok(vec![r])
}

use fsm::domain::Label;
use fsm::layout;

#[test]
fn harm_scenarios_and_report_run_end_to_end() {
    let d = tempfile::tempdir().unwrap();
    let p = setup(d.path());
    let opts = RunOptions::default();
    let mut run = Run::open(&p, opts).unwrap();
    pipeline::run_harm(&mut run, &p).unwrap();
    let up = Upstream {
        statistics: &upstream_stats,
        physics: &upstream_physics,
        physics_same_fits: &upstream_physics,
    };
    let reports = run_scenarios(&mut run, &p, opts, &up).unwrap();
    assert!(reports.iter().any(|r| r.stage == "scenario belts-90"));
    pipeline::run_report(&mut run, &p).unwrap();
    let reports = run.finish().unwrap();
    assert!(reports.iter().any(|r| r.stage == "report"));
    let out = p.output_dir();

    // Weight-only scenario: change against the baseline only; harm vectors reused.
    let ch = read_parquet(out.join("scenarios/belts-90/change.parquet")).unwrap();
    let refs = ch.column("reference").unwrap().str().unwrap();
    assert!(refs.iter().all(|r| r == Some("baseline")));
    // Re-simulated scenario: also against the unmodified vehicles under its own weights, where
    // car-only columns cannot change.
    let ch = read_parquet(out.join("scenarios/soft/change.parquet")).unwrap();
    let un = ch
        .lazy()
        .filter(col("reference").eq(lit("unmodified_vehicles")))
        .collect()
        .unwrap();
    assert_eq!(un.height(), 49);
    let label = un.column("column").unwrap().str().unwrap();
    let change = un.column("change").unwrap().f64().unwrap();
    for (l, c) in label.iter().zip(change.iter()) {
        let c = c.unwrap();
        if matches!(l, Some("single_car") | Some("car_car")) {
            assert_eq!(c, 0.0, "{l:?}");
        }
    }
    let info: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("scenarios/soft/scenario.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(info["resimulated"], true);

    // The report: self-contained HTML with inline SVG, Markdown with its SVGs beside it.
    let html = std::fs::read_to_string(out.join(layout::REPORT_HTML)).unwrap();
    assert!(html.contains("<svg") && !html.contains("<script") && !html.contains("src=\"http"));
    for needle in [
        "Figure 5",
        "Figure 9",
        "Figure 10",
        "Figure 11",
        "Table 2",
        "What the model is not yet good at",
        "Car occupants worse off",
        "AIS 3–6 rising with LTV share",
        "helping the LTV",
        "Dose-response: injury by crash severity and restraint",
        "What the simulated body regions account for",
        "Where <code>belts-90</code> moves occupants",
    ] {
        assert!(html.contains(needle), "report.html lacks {needle}");
    }
    // Inline code is rendered, never shown as literal backticks in headings or text.
    for line in html
        .lines()
        .filter(|l| l.starts_with("<h") || l.starts_with("<p"))
    {
        assert!(
            !line.contains('`'),
            "literal backtick in report.html: {line}"
        );
    }
    let md = std::fs::read_to_string(out.join(layout::REPORT_MD)).unwrap();
    for f in ["fig05_all.svg", "fig10_car_ltv.svg", "fig11_fleet_mix.svg"] {
        assert!(md.contains(&format!("]({f})")), "{f} not linked");
        assert!(out.join(f).is_file(), "{f} not written");
    }
    // Optional tables the fixture lacks are named, not fatal.
    assert!(md.contains("No row ledger") && md.contains("No PDF fits"));
    assert!(md.contains("No surrogate checks") && md.contains("No approximating functions"));

    // A second run reuses everything.
    let mut run = Run::open(&p, opts).unwrap();
    let r = pipeline::run_harm(&mut run, &p).unwrap();
    assert_eq!(r.status, "cached");
    let again = run_scenarios(&mut run, &p, opts, &up).unwrap();
    assert!(again
        .iter()
        .filter(|r| r.stage.starts_with("scenario"))
        .all(|r| r.status == "cached"));
}

#[test]
fn report_numbers_match_the_tables() {
    let d = tempfile::tempdir().unwrap();
    let p = setup(d.path());
    let mut run = Run::open(&p, RunOptions::default()).unwrap();
    pipeline::run_harm(&mut run, &p).unwrap();
    // Until the run finishes its outputs are in its staging folder.
    let out = run.out_dir().to_path_buf();
    // The occupant stage's tables, when present, get their own section.
    let mut checks = df!("check" => ["hic36", "chest_g"], "condition" => ["a", "b"],
        "surrogate" => [680.0, 48.0], "target_low" => [660.0, 49.5],
        "target_high" => [690.0, 54.5], "source" => ["s", "s"], "pass" => [true, false])
    .unwrap();
    fsm::table::write_parquet(out.join(layout::OCCUPANT_CHECKS), &mut checks).unwrap();
    let mut fits = df!("vehicle" => ["car", "ltv"], "size" => ["m50", "m50"],
        "seat" => ["driver", "driver"], "belt" => ["belted", "belted"],
        "airbag" => ["available", "available"], "target" => ["chest_g", "chest_g"],
        "n" => [40i64, 40], "r2" => [0.9, 0.8], "rmse" => [2.0, 3.0], "loo_rmse" => [2.5, 3.5])
    .unwrap();
    fsm::table::write_parquet(out.join(layout::APPROX_FITS), &mut fits).unwrap();
    // with its regression-quality summary beside it, as the occupant stage writes them (the
    // report shows the summary; it does not summarise the fits again)
    let summary = fsm::occupant::approx::quality_markdown(&fits).unwrap();
    std::fs::write(out.join(layout::APPROX_QUALITY), summary).unwrap();
    let outside = checks["pass"]
        .bool()
        .unwrap()
        .iter()
        .filter(|p| *p == Some(false))
        .count();
    let report = fsm::report::build(&out, "t").unwrap();
    let line = format!(
        "{outside} of {} checks outside their target",
        checks.height()
    );
    assert!(report.md.contains(&line), "{line:?} missing");
    assert!(report
        .md
        .contains("| chest_g | 2 | 40–40 | 0.800 | 0.900 | 3.000 | 3.500 | 3.500 | ltv/m50/driver/belted/available |"));
    // The AIS 3+ model share of all occupants, recomputed from the fixture, appears in the report.
    let f = fixture(21);
    let (e, total) = f.expected(|_| true);
    let serious: f64 = e[3..].iter().sum::<f64>() / total;
    assert!(
        report.md.contains(&format!("{:.2}%", 100.0 * serious)),
        "AIS 3+ share {serious} missing"
    );
    // Car : LTV ratio of figure 10's table.
    let (car, _) = f.expected(|c| {
        c.crash.mode.as_str() == "headon"
            && c.crash.vehicle.as_str() == "car"
            && c.crash.partner.as_str() == "ltv"
    });
    let (ltv, _) = f.expected(|c| {
        c.crash.mode.as_str() == "headon"
            && c.crash.vehicle.as_str() == "ltv"
            && c.crash.partner.as_str() == "car"
    });
    let ratio = car[3..].iter().sum::<f64>() / ltv[3..].iter().sum::<f64>();
    assert!(
        report.md.contains(&format!("{ratio:.2} : 1")),
        "ratio {ratio:.2}"
    );
    // Deleting a table turns a section into a note.
    std::fs::remove_file(out.join(layout::FLEET_MIX)).unwrap();
    std::fs::write(out.join(layout::HARM), b"not parquet").unwrap();
    let r = fsm::report::build(&out, "t").unwrap();
    assert!(r.md.contains("No fleet-mix sweep") && r.md.contains("could not be read"));
    assert!(fsm::report::build(&out.join("nope"), "t").is_err());
}

#[test]
fn the_shipped_scenario_files_load_as_scenarios_of_the_baseline() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let base = Pipeline::load(dir.join("baseline.toml")).unwrap();
    let scen = fsm::pipeline::scenarios::load_scenarios(&base).unwrap();
    let names: Vec<&str> = scen.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        ["ltv-stiffness", "belt-use-90", "airbags-everywhere"]
    );
    for s in &scen {
        assert!(
            !fsm::pipeline::scenarios::changes_statistics(&base, s),
            "{}",
            s.name
        );
        assert_eq!(s.years, base.years);
        assert_eq!(s.vehicle.car_model, base.vehicle.car_model);
    }
    // every value a scenario file sets is the loaded scenario's
    let file = |f: &str| -> toml::Table {
        toml::from_str(&std::fs::read_to_string(dir.join(f)).unwrap()).unwrap()
    };
    let ltv = &scen[0];
    let ltv_file = file("ltv-stiffness.toml");
    assert!(fsm::pipeline::scenarios::changes_physics(&base, ltv));
    assert_eq!(
        Some(ltv.vehicle.ltv_stiffness),
        ltv_file["vehicle"]["ltv_stiffness"].as_float()
    );
    assert_ne!(ltv.vehicle.ltv_stiffness, base.vehicle.ltv_stiffness);
    assert_eq!(
        ltv.harm.weights.airbag_rate,
        ltv_file["harm"]["weights"]["airbag_rate"].as_float()
    );
    assert!(!fsm::pipeline::scenarios::changes_physics(&base, &scen[1]));
    assert_eq!(
        scen[1].harm.weights.belt_rate,
        file("belt-use-90.toml")["harm"]["weights"]["belt_rate"].as_float()
    );
    assert!(scen[1].harm.weights.belt_rate.is_some());
    assert_eq!(
        base.harm.fleet_mix.ltv_shares.len(),
        file("baseline.toml")["harm"]["fleet_mix"]["ltv_shares"]
            .as_array()
            .unwrap()
            .len()
    );
}
