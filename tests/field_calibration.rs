//! The field calibration on real CDS: `fsm calibrate` fits on the fit years alone and records
//! what it read; the unsimulated regions' term reproduces the cells it was fitted on, as an
//! independent run of the harm stage shows; the shipped table is the one the shared data gives;
//! and leave-one-year-out never lets a fold see the year it is judged on.

use crate::common;
use crate::common::columns;

use fsm::field_fit::FieldCalibration;
use fsm::layout;
use fsm::pipeline::calibration::{self, Physics};
use fsm::pipeline::{Pipeline, Years};
use indicatif::ProgressBar;
use polars::prelude::*;
use std::path::Path;

fn pipeline(raw: &Path, years: &str) -> Pipeline {
    let mut p = Pipeline::load(common::project_path("pipelines/baseline.toml")).unwrap();
    p.apply_overrides(&fsm::pipeline::settings::Overrides {
        raw: Some(raw.to_path_buf()),
        years: Some(years.parse().unwrap()),
    });
    p
}

fn occupants(p: &Pipeline) -> DataFrame {
    fsm::cds::ingest(
        &p.raw_dir(),
        p.years.as_slice(),
        &p.subset,
        &ProgressBar::hidden(),
    )
    .unwrap()
    .occupants
}

/// MAIS 3+ rows of sample `all`, every air bag and vehicle, by band × belt:
/// (band, belt) → (model, field, field rows).
/// `fsm <command> pipelines/baseline.toml --raw RAW <rest> --out OUT`, which must succeed.
fn fsm_on_baseline(raw: &Path, args: &[&str], out: &Path) {
    let (command, rest) = args.split_first().expect("a command");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_fsm"))
        .arg(command)
        .arg(common::project_path("pipelines/baseline.toml"))
        .arg("--raw")
        .arg(raw)
        .args(rest)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "fsm {args:?}: {}",
        String::from_utf8_lossy(&status.stderr)
    );
}

fn mais3_cells(dose: &DataFrame) -> Vec<(String, String, f64, f64, i64)> {
    cells_of(dose, "mais3plus")
}

fn cells_of(dose: &DataFrame, outcome: &str) -> Vec<(String, String, f64, f64, i64)> {
    cells_where(dose, outcome, col("belt").neq(lit("all")))
}

/// Each band's row with both belt states together.
fn band_rows(dose: &DataFrame, outcome: &str) -> Vec<(String, String, f64, f64, i64)> {
    cells_where(dose, outcome, col("belt").eq(lit("all")))
}

fn cells_where(
    dose: &DataFrame,
    outcome: &str,
    belt: Expr,
) -> Vec<(String, String, f64, f64, i64)> {
    let d = dose
        .clone()
        .lazy()
        .filter(
            col("sample")
                .eq(lit("all"))
                .and(col("airbag").eq(lit("all")))
                .and(col("vehicle").eq(lit("all")))
                .and(col("band").neq(lit("all")))
                .and(belt)
                .and(col("outcome").eq(lit(outcome))),
        )
        .collect()
        .unwrap();
    let (s, f) = (columns::all_strs, columns::all_f64s);
    let rows = columns::all_i64s(&d, "field_rows");
    let (band, belt, model, field) = (
        s(&d, "band"),
        s(&d, "belt"),
        f(&d, "model_share"),
        f(&d, "field_share"),
    );
    (0..d.height())
        .map(|i| {
            (
                band[i].clone(),
                belt[i].clone(),
                model[i],
                field[i],
                rows[i],
            )
        })
        .collect()
}

#[test]
fn calibrate_fits_the_fit_years_alone_and_its_term_reproduces_their_cells() {
    let Some(raw) = common::real_data_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal.toml");
    fsm_on_baseline(&raw, &["calibrate", "--fit-years", "2005-2006"], &out);
    let cal = FieldCalibration::load_or_embedded(Some(&out)).unwrap();
    assert_eq!(cal.fit_years.to_string(), "2005-2006");
    // it read the fit years' tables and nothing else, and says so with their hashes
    let mut names: Vec<&str> = cal.input.iter().map(|f| f.file.as_str()).collect();
    names.sort_unstable();
    assert_eq!(
        names,
        [
            "gv2005.csv",
            "gv2006.csv",
            "oa2005.csv",
            "oa2006.csv",
            "ve2005.csv",
            "ve2006.csv"
        ]
    );
    for f in &cal.input {
        assert_eq!(
            f.sha256,
            common::sha256_of(&raw.join(&f.file)),
            "{}",
            f.file
        );
    }
    let term = cal.other_regions.clone().expect("the term is fitted");

    // An independent run of the harm stage on the fit years with the table applied: each cell
    // the term was fitted on (enough rows, q > 0) now has the field's MAIS 3+ share; a cell at
    // q = 0 is one the physics already reaches.
    let p = pipeline(&raw, "2005-2006");
    let occ = occupants(&p);
    let physics = Physics::compute(&p, &ProgressBar::hidden()).unwrap();
    let years: Years = "2005-2006".parse().unwrap();
    let with = calibration::harm_on(&p, &occ, &years, &physics, &cal, false).unwrap();
    let without = calibration::harm_on(&p, &occ, &years, &physics, &cal, true).unwrap();
    // The crashes without a delta-V: their severity scale makes the model's MAIS 3+ share of
    // all occupants the fit years' field share (the term refitted at that scale after it), and
    // the evidence the table records is the field's, recomputed here row by row.
    let u = cal.unknown_delta_v.clone().expect("the scale is fitted");
    assert!(u.scale > 0.2 && u.scale < 2.0, "scale {}", u.scale);
    let (model3, field3) = all_occupants_mais3plus(&with.validation);
    assert!((field3 - u.field_share).abs() < 1e-12);
    eprintln!(
        "fit-year MAIS 3+: model {model3} field {field3} scale {}",
        u.scale
    );
    assert!(
        (model3 - field3).abs() < 5e-5,
        "model {model3} vs field {field3}"
    );
    let (w_unknown, w_all, s_u, m_u, s_k, m_k) = evidence_by_rows(&occ);
    assert!((u.unknown_share - w_unknown / w_all).abs() < 1e-12);
    assert!((u.unknown_mais3plus - s_u / m_u).abs() < 1e-12);
    assert!((u.known_mais3plus - s_k / m_k).abs() < 1e-12);
    assert_eq!(u.rows, occ.height());
    // The minor-injury part, fitted last: where it is above 0, each crash mode's MAIS 1+ share
    // of all its occupants is the field's, recomputed here from the rows; where it is 0 the
    // model already reached the field. The recorded model share is the one it solved from.
    assert_eq!(term.minor.len(), 2);
    for m in &term.minor {
        let model = mode_at_least(&with.validation, &m.mode, 1);
        let field = field_mais1plus_by_rows(&occ, &m.mode);
        eprintln!("{} MAIS 1+: model {model} field {field} p {}", m.mode, m.p);
        if m.p > 0.0 {
            assert!(
                (model - field).abs() < 1e-9,
                "{}: {model} vs {field}",
                m.mode
            );
            assert!((m.model_share + m.p * (1.0 - m.model_share) - field).abs() < 1e-9);
        } else {
            assert!(m.model_share >= field - 1e-12, "{}", m.mode);
        }
    }
    let with_dose = with.dose_response.clone();
    let (with, without) = (
        mais3_cells(&with.dose_response),
        mais3_cells(&without.dose_response),
    );
    assert_eq!(with.len(), 8);
    let mut fitted = 0;
    for ((band, belt, model, field, rows), (_, _, physics_only, _, _)) in with.iter().zip(&without)
    {
        let c = term
            .cell
            .iter()
            .find(|c| &c.band == band && &c.belt == belt)
            .unwrap();
        assert!(
            (c.physics_share - physics_only).abs() < 1e-12,
            "{band} {belt}"
        );
        if c.pooled {
            assert!(*rows < term.min_rows as i64);
            continue;
        }
        if c.q > 0.0 {
            assert!(
                (model - field).abs() < 1e-9,
                "{band} {belt}: {model} vs {field}"
            );
            fitted += 1;
        } else {
            assert!(physics_only >= field, "{band} {belt}");
            assert!((model - physics_only).abs() < 1e-12);
        }
    }
    assert!(fitted >= 4, "{fitted} cells fitted");
    // The level shares by band: a band's MAIS 4+, 5+, 6+ shares are its field shares, except
    // where a level took the all-band value (few rows) or was pooled with a neighbour (the
    // physics above the field at one level and below at the next) or clamped to 0 or 1.
    assert_eq!(term.severity.len(), 4);
    let mut exact = 0;
    for (i, k) in (4..=6).enumerate() {
        let rows = band_rows(&with_dose, &format!("mais{k}plus"));
        for (band, _, model, field, _) in rows {
            let sv = term.severity.iter().find(|s| s.band == band).unwrap();
            let r = sv.given_serious;
            let merged = (i > 0 && r[i] == r[i - 1]) || (i < 2 && r[i] == r[i + 1]);
            if sv.pooled[i] || merged || r[i] == 0.0 || r[i] == 1.0 {
                continue;
            }
            assert!(
                (model - field).abs() < 1e-9,
                "band {band}, MAIS {k}+: {model} vs {field}"
            );
            exact += 1;
        }
    }
    assert!(exact >= 3, "{exact} band levels fitted exactly");
    // the run records what it applied
    let terms = with_terms(&cal, &p, &occ, &physics);
    assert_eq!(terms, (28 + 8 + 3 + 4 * 3 + 2, "2005-2006".to_string()));
}

/// (model, field) MAIS 3+ share of all occupants in a validation table (sample `all`).
fn all_occupants_mais3plus(v: &DataFrame) -> (f64, f64) {
    let s = |c: &str| v.column(c).unwrap().str().unwrap().clone();
    let (sample, mode, vehicle, partner) = (s("sample"), s("mode"), s("vehicle"), s("partner"));
    let mais = v.column("mais").unwrap().i32().unwrap().clone();
    let f = |c: &str| v.column(c).unwrap().f64().unwrap().clone();
    let (model, field) = (f("model_at_least"), f("field_at_least"));
    let i = (0..v.height())
        .find(|&i| {
            sample.get(i) == Some("all")
                && mode.get(i) == Some("all")
                && vehicle.get(i) == Some("all")
                && partner.get(i) == Some("all")
                && mais.get(i) == Some(3)
        })
        .expect("the all-occupant MAIS 3+ row");
    (model.get(i).unwrap(), field.get(i).unwrap())
}

/// The model's MAIS k+ share of one crash mode's occupants (every vehicle and partner) in a
/// validation table, sample `all`.
fn mode_at_least(v: &DataFrame, mode: &str, k: i32) -> f64 {
    let s = |c: &str| v.column(c).unwrap().str().unwrap().clone();
    let (sample, m, vehicle, partner) = (s("sample"), s("mode"), s("vehicle"), s("partner"));
    let mais = v.column("mais").unwrap().i32().unwrap().clone();
    let model = v.column("model_at_least").unwrap().f64().unwrap().clone();
    let i = (0..v.height())
        .find(|&i| {
            sample.get(i) == Some("all")
                && m.get(i) == Some(mode)
                && vehicle.get(i) == Some("all")
                && partner.get(i) == Some("all")
                && mais.get(i) == Some(k)
        })
        .expect("the mode's row");
    model.get(i).unwrap()
}

/// The field's weighted MAIS 1+ share of one crash mode's occupants with a known MAIS (0–6),
/// by a plain loop over the rows.
fn field_mais1plus_by_rows(occ: &DataFrame, mode: &str) -> f64 {
    let m = occ.column("mode").unwrap().str().unwrap().clone();
    let mais = occ.column("mais").unwrap().i32().unwrap().clone();
    let w = occ.column("ratwgt").unwrap().f64().unwrap().clone();
    let (mut injured, mut known) = (0.0, 0.0);
    for i in 0..occ.height() {
        if m.get(i) != Some(mode) {
            continue;
        }
        if let Some(level) = mais.get(i).filter(|l| *l <= 6) {
            let wi = w.get(i).unwrap();
            known += wi;
            if level >= 1 {
                injured += wi;
            }
        }
    }
    injured / known
}

/// Weights of the rows without a delta-V (no DVTOTAL, no DVEST band) and of all rows, then
/// MAIS 3+ and MAIS-known weights of the rows without and with one, by a plain loop.
fn evidence_by_rows(occ: &DataFrame) -> (f64, f64, f64, f64, f64, f64) {
    let dv = occ.column("delta_v_kph").unwrap().f64().unwrap().clone();
    let band = occ.column("dv_est_band").unwrap().i32().unwrap().clone();
    let mais = occ.column("mais").unwrap().i32().unwrap().clone();
    let w = occ.column("ratwgt").unwrap().f64().unwrap().clone();
    let mut t = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..occ.height() {
        let wi = w.get(i).unwrap();
        let unknown = dv.get(i).is_none() && band.get(i).is_none();
        t.1 += wi;
        if unknown {
            t.0 += wi;
        }
        if let Some(m) = mais.get(i).filter(|m| *m <= 6) {
            let serious = if m >= 3 { wi } else { 0.0 };
            if unknown {
                t.2 += serious;
                t.3 += wi;
            } else {
                t.4 += serious;
                t.5 += wi;
            }
        }
    }
    t
}

fn with_terms(
    cal: &FieldCalibration,
    p: &Pipeline,
    occ: &DataFrame,
    ph: &Physics,
) -> (usize, String) {
    let years = p.years.clone();
    let h = calibration::harm_on(p, occ, &years, ph, cal, false).unwrap();
    let fy = h
        .field_terms
        .column("fit_years")
        .unwrap()
        .str()
        .unwrap()
        .get(0)
        .unwrap()
        .to_string();
    (h.field_terms.height(), fy)
}

/// The shipped table is what `fsm calibrate` gives on the shared data's fit years: its input
/// hashes are those files' (a stale table fails here).
#[test]
fn the_shipped_table_was_fitted_on_the_shared_data() {
    let Some(raw) = common::real_data_dir() else {
        return;
    };
    let cal = FieldCalibration::embedded();
    assert_eq!(cal.fit_years.to_string(), "2005-2009");
    assert_eq!(cal.input.len(), 15);
    for f in &cal.input {
        assert_eq!(
            f.sha256,
            common::sha256_of(&raw.join(&f.file)),
            "{}",
            f.file
        );
    }
    assert!(cal.other_regions.is_some());
    assert!(cal.unknown_delta_v.is_some());
}

/// Leave-one-year-out on 2005-2007: each fold's term is fitted without its held-out year —
/// rewriting that year's injuries leaves its own fold's term exactly as it was and moves the
/// other folds' — and every fold is judged on its year alone.
#[test]
fn leave_one_year_out_never_sees_the_year_it_judges() {
    let Some(raw) = common::real_data_dir() else {
        return;
    };
    let p = pipeline(&raw, "2005-2007");
    let occ = occupants(&p);
    let physics = Physics::compute(&p, &ProgressBar::hidden()).unwrap();
    let write = |dir: &Path, occ: &DataFrame| {
        fsm::table::write_parquet(dir.join(layout::OCCUPANTS), &mut occ.clone()).unwrap();
        fsm::table::write_parquet(
            dir.join(layout::HARM_VECTORS),
            &mut physics.harm_vectors.clone(),
        )
        .unwrap();
        fsm::table::write_parquet(
            dir.join(layout::PULSE_FEATURES),
            &mut physics.pulse_features.clone(),
        )
        .unwrap();
    };
    let terms = |t: &DataFrame, held: i32| -> Vec<f64> {
        let rows = t
            .clone()
            .lazy()
            .filter(
                col("held_out")
                    .eq(lit(held))
                    .and(col("table").eq(lit("term"))),
            )
            .collect()
            .unwrap();
        columns::all_f64s(&rows, "model_share")
    };
    let a = tempfile::tempdir().unwrap();
    write(a.path(), &occ);
    let base = calibration::loyo(&p, a.path(), &ProgressBar::hidden()).unwrap();
    let held: Vec<i32> = base
        .column("held_out")
        .unwrap()
        .i32()
        .unwrap()
        .unique()
        .unwrap()
        .sort(false)
        .iter()
        .map(|v| v.unwrap())
        .collect();
    assert_eq!(held, [2005, 2006, 2007]);
    let fit_years = base.column("fit_years").unwrap().str().unwrap().clone();
    let held_col = base.column("held_out").unwrap().i32().unwrap().clone();
    for i in 0..base.height() {
        let (h, fy) = (held_col.get(i).unwrap(), fit_years.get(i).unwrap());
        assert!(!fy.contains(&h.to_string()), "fold {h} fitted on {fy}");
    }

    // every 2005 occupant made MAIS 6: the fold judged on 2005 cannot tell
    let mut changed = occ.clone();
    let year = changed
        .column("year")
        .unwrap()
        .cast(&DataType::Int64)
        .unwrap();
    let is05: Vec<bool> = year
        .i64()
        .unwrap()
        .iter()
        .map(|y| y == Some(2005))
        .collect();
    let mais = changed
        .column("mais")
        .unwrap()
        .cast(&DataType::Int64)
        .unwrap();
    let new: Vec<Option<i64>> = mais
        .i64()
        .unwrap()
        .iter()
        .zip(&is05)
        .map(|(m, &y)| if y && m.is_some() { Some(6) } else { m })
        .collect();
    let dtype = changed.column("mais").unwrap().dtype().clone();
    changed
        .with_column(Series::new("mais".into(), new).cast(&dtype).unwrap().into())
        .unwrap();
    let b = tempfile::tempdir().unwrap();
    write(b.path(), &changed);
    let moved = calibration::loyo(&p, b.path(), &ProgressBar::hidden()).unwrap();
    assert_eq!(terms(&base, 2005), terms(&moved, 2005));
    assert_ne!(terms(&base, 2006), terms(&moved, 2006));
    assert_ne!(terms(&base, 2007), terms(&moved, 2007));
}

/// The baseline on the real 2005-2011 data: the restraint scenarios lower serious injury in
/// every column and level of their change tables (the field's belts and air bags do), the
/// paper's head-on finding holds (car occupants worse off than LTV occupants in car-LTV
/// crashes), and the run records the field-fitted parameters it applied.
#[test]
fn restraint_scenarios_lower_serious_injury_everywhere_on_real_data() {
    let Some(raw) = common::real_data_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // The replicate intervals are checked by CI's real run (`.ci/run`), not here.
    fsm_on_baseline(
        &raw,
        &["run", "--years", "2005-2011", "--replicates", "0"],
        &out,
    );
    for scenario in ["belt-use-90", "airbags-everywhere"] {
        let c =
            fsm::table::read_parquet(out.join("scenarios").join(scenario).join("change.parquet"))
                .unwrap()
                .lazy()
                .filter(col("mais").gt_eq(lit(3)))
                .collect()
                .unwrap();
        assert_eq!(c.height(), 4 * 7, "{scenario}");
        let worst = c.column("change").unwrap().f64().unwrap().max().unwrap();
        assert!(worst < 0.0, "{scenario}: a MAIS 3-6 cell rises by {worst}");
    }
    let h = fsm::table::read_parquet(out.join(layout::HARM)).unwrap();
    let serious = |vehicle: &str, partner: &str| -> f64 {
        let g = h
            .clone()
            .lazy()
            .filter(
                col("mode")
                    .eq(lit("headon"))
                    .and(col("vehicle").eq(lit(vehicle)))
                    .and(col("partner").eq(lit(partner)))
                    .and(col("mais").gt_eq(lit(3))),
            )
            .collect()
            .unwrap();
        g.column("share").unwrap().f64().unwrap().sum().unwrap()
    };
    assert!(serious("car", "ltv") > serious("ltv", "car"));
    let terms = fsm::table::read_parquet(out.join(layout::FIELD_TERMS)).unwrap();
    let q = terms
        .column("quantity")
        .unwrap()
        .str()
        .unwrap()
        .iter()
        .filter(|v| *v == Some("other_regions_q"))
        .count();
    assert_eq!(q, 8);
    // The report shows the minor-injury part's own quantity, each mode's MAIS 1+ share, in every
    // sample: in sample (fit years) beside out of sample (check years).
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let at = md
        .find("MAIS 1+ share by crash mode")
        .expect("the minor-injury table");
    let table: Vec<&str> = md[at..]
        .lines()
        .skip(4)
        .take_while(|l| l.starts_with('|'))
        .collect();
    assert_eq!(table.len(), 3 * 2, "{table:?}");
    for sample in [
        "all (partly in sample)",
        "fit (in sample)",
        "check (out of sample)",
    ] {
        for mode in ["single", "headon"] {
            assert!(
                table.iter().any(|l| l.starts_with(&format!("| {sample} |"))
                    && l.contains(&format!("| {mode} |"))),
                "{sample} {mode}: {table:?}"
            );
        }
    }
}
