//! The ingest proper, on typed GV / VE / OA frames of all years (Polars lazy): quarantine rows
//! that cannot be used, link VE and OA to GV, classify each vehicle's crash, apply the occupant
//! rules, and give every input row one status — kept, excluded by a named rule, or quarantined.

use polars::prelude::*;

use super::quarantine::{self, apply};
use super::read::{TableKind, LINE};
use super::sas::missing_column;
use super::subset::{self, SubsetSettings};
use super::typing::{fault_column, Q_COLUMN, Q_REASON, Q_VALUE};
use super::CdsError;
use crate::domain::Mode;

/// The GV value faults of a vehicle, carried to its occupants (the OA frame has its own
/// `DVTOTAL`-free fault columns, so the names differ).
const VEH_FAULT_DVTOTAL: &str = "__veh_vf_DVTOTAL";
const VEH_FAULT_DVEST: &str = "__veh_vf_DVEST";

const CASE: [&str; 3] = ["year", "PSU", "CASENO"];
const VEHICLE: [&str; 4] = ["year", "PSU", "CASENO", "VEHNO"];

fn cols(names: &[&str]) -> Vec<Expr> {
    names.iter().map(|n| col(*n)).collect()
}

fn null_str() -> Expr {
    lit(NULL).cast(DataType::String)
}

/// Row statuses of the three tables and the in-scope occupants.
pub(crate) struct Statuses {
    pub(crate) gv: DataFrame,
    pub(crate) ve: DataFrame,
    pub(crate) oa: DataFrame,
    pub(crate) occupants: DataFrame,
}

/// `status` / `rule` columns from the quarantine mark and an exclusion rule expression.
fn status_columns(rule: Expr) -> [Expr; 2] {
    let q = col(Q_REASON).is_not_null();
    [
        when(q.clone())
            .then(lit(super::ledger::QUARANTINED))
            .when(rule.clone().is_not_null())
            .then(lit(super::ledger::EXCLUDED))
            .otherwise(lit(super::ledger::KEPT))
            .alias("status"),
        when(q).then(col(Q_REASON)).otherwise(rule).alias("rule"),
    ]
}

fn status_select(table: TableKind, extra: &[&str]) -> Vec<Expr> {
    let mut v = cols(&["year", "file", LINE, "PSU", "CASENO", "VEHNO"]);
    v.extend(cols(extra));
    v.extend(cols(&[
        "RATWGT", "status", "rule", Q_REASON, Q_COLUMN, Q_VALUE,
    ]));
    v.extend(
        quarantine::fault_columns(table)
            .iter()
            .map(|c| col(c.as_str())),
    );
    v
}

/// Classify and give every row of the three tables a status (see the module doc).
pub fn run(
    gv: DataFrame,
    ve: DataFrame,
    oa: DataFrame,
    s: &SubsetSettings,
) -> Result<Statuses, CdsError> {
    let missing = super::sas::MissingTable::load(s.sas_missing_file.as_deref())
        .map_err(CdsError::MissingCodes)?;
    let (gv, ve, oa) = quarantine_and_link(gv, ve, oa)?;
    let vehicles = classify_vehicles(vehicle_frame(&gv, &ve, s)?, s)?;
    let with_vehicle = |df: &DataFrame| {
        df.clone().lazy().join(
            vehicles.clone().lazy(),
            cols(&VEHICLE),
            cols(&VEHICLE),
            JoinArgs::new(JoinType::Left),
        )
    };
    let gv_status = with_vehicle(&gv)
        .with_columns(status_columns(col("veh_rule")))
        .select(status_select(TableKind::Gv, &[]))
        .collect()?;
    let ve_status = with_vehicle(&ve)
        .with_columns(status_columns(col("veh_rule")))
        .select(status_select(TableKind::Ve, &[]))
        .collect()?;
    let oa_rule = when(col("veh_rule").is_not_null())
        .then(col("veh_rule"))
        .when(subset::seat_expr(col("SEATPOS"), s).is_null())
        .then(lit("seat"))
        .when(col("AGE").lt(lit(s.min_age)).fill_null(lit(false)))
        .then(lit("age"))
        .otherwise(null_str());
    let oa_all = with_vehicle(&oa)
        .with_columns(status_columns(oa_rule))
        .collect()?;
    let oa_status = oa_all
        .clone()
        .lazy()
        .select(status_select(TableKind::Oa, &["OCCNO"]))
        .collect()?;
    Ok(Statuses {
        gv: gv_status,
        ve: ve_status,
        oa: oa_status,
        occupants: occupant_frame(oa_all, s, &missing)?,
    })
}

fn usable() -> Expr {
    col(Q_REASON).is_null()
}

fn keys_present(names: &[&str]) -> Expr {
    names
        .iter()
        .fold(lit(true), |a, n| a.and(col(*n).is_not_null()))
}

/// The three tables with their quarantine marks: GV's own, and VE's and OA's own plus their
/// link to a usable GV row.
fn quarantine_and_link(
    gv: DataFrame,
    ve: DataFrame,
    oa: DataFrame,
) -> Result<(DataFrame, DataFrame, DataFrame), CdsError> {
    let gv = apply(
        quarantine::mark_values(gv.lazy(), TableKind::Gv),
        quarantine::row_checks(TableKind::Gv)?,
    )
    .collect()?;
    // One row per GV vehicle key: does a usable GV row exist for it?
    let gv_keys = gv
        .clone()
        .lazy()
        .filter(keys_present(&VEHICLE))
        .group_by(cols(&VEHICLE))
        .agg([usable().any(true).alias("gv_usable")]);
    let link = |lf: LazyFrame, table: TableKind| -> Result<DataFrame, CdsError> {
        let lf = apply(
            quarantine::mark_values(lf, table),
            quarantine::row_checks(table)?,
        )
        .join(
            gv_keys.clone(),
            cols(&VEHICLE),
            cols(&VEHICLE),
            JoinArgs::new(JoinType::Left),
        );
        Ok(apply(lf, quarantine::link_checks()).collect()?)
    };
    let ve = link(ve.lazy(), TableKind::Ve)?;
    let oa = link(oa.lazy(), TableKind::Oa)?;
    Ok((gv, ve, oa))
}

/// One row per usable GV vehicle: its delta-V, class, exterior (from its usable VE row) and the
/// number of vehicles of its case.
fn vehicle_frame(
    gv: &DataFrame,
    ve: &DataFrame,
    s: &SubsetSettings,
) -> Result<DataFrame, CdsError> {
    // Vehicles per case count every GV row with a key, usable or not: a quarantined vehicle
    // was still in the crash.
    let n_veh = gv
        .clone()
        .lazy()
        .filter(keys_present(&VEHICLE))
        .group_by(cols(&CASE))
        .agg([col("VEHNO").n_unique().cast(DataType::Int32).alias("n_veh")]);
    let exterior = ve.clone().lazy().filter(usable()).select([
        col("year"),
        col("PSU"),
        col("CASENO"),
        col("VEHNO"),
        col("GAD1"),
        col("DOF1"),
        col("OBJCONT1"),
        col("EXTENT1"),
        lit(true).alias("has_ve"),
    ]);
    Ok(gv
        .clone()
        .lazy()
        .filter(usable())
        .select([
            col("year"),
            col("PSU"),
            col("CASENO"),
            col("VEHNO"),
            col("DVTOTAL"),
            col("DVEST"),
            col(missing_column("DVTOTAL")),
            col(missing_column("DVEST")),
            col(fault_column("DVTOTAL").as_str()),
            col(fault_column("DVEST").as_str()),
            subset::class_expr(col("BODYTYPE"), s).alias("class"),
        ])
        .join(
            exterior,
            cols(&VEHICLE),
            cols(&VEHICLE),
            JoinArgs::new(JoinType::Left),
        )
        .join(
            n_veh,
            cols(&CASE),
            cols(&CASE),
            JoinArgs::new(JoinType::Left),
        )
        .with_columns([
            col("has_ve").fill_null(lit(false)),
            subset::frontal_expr(col("GAD1"), col("DOF1"), s).alias("frontal"),
        ])
        .collect()?)
}

/// The vehicle rule each vehicle fails first (`veh_rule`, null when it passes all), with its
/// mode, class and partner's class.
fn classify_vehicles(veh: DataFrame, s: &SubsetSettings) -> Result<DataFrame, CdsError> {
    // The other vehicle of a two-vehicle case.
    let other = veh.clone().lazy().select([
        col("year"),
        col("PSU"),
        col("CASENO"),
        col("VEHNO").alias("p_vehno"),
        col("class").alias("p_class"),
        col("frontal").alias("p_frontal"),
    ]);
    let pairs = veh
        .clone()
        .lazy()
        .filter(col("n_veh").eq(lit(2)))
        .select(cols(&VEHICLE))
        .join(
            other,
            cols(&CASE),
            cols(&CASE),
            JoinArgs::new(JoinType::Inner),
        )
        .filter(col("VEHNO").neq(col("p_vehno")));

    let single = col("n_veh").eq(lit(1)).and(lit(s.has_mode(Mode::Single)));
    let headon = col("n_veh").eq(lit(2)).and(lit(s.has_mode(Mode::HeadOn)));
    let contact = if s.headon_contact_partner {
        col("OBJCONT1").eq(col("p_vehno")).fill_null(lit(false))
    } else {
        lit(true)
    };
    let partner_frontal = if s.headon_partner_frontal {
        col("p_frontal").fill_null(lit(false))
    } else {
        lit(true)
    };
    let rule = when(col("class").is_null())
        .then(lit("body_type"))
        .when(col("has_ve").not())
        .then(lit("no_exterior"))
        .when(col("frontal").not())
        .then(lit("not_frontal"))
        .when(single.clone().or(headon.clone()).not())
        .then(lit("vehicle_count"))
        .when(
            single
                .clone()
                .and(subset::fixed_object_expr(col("OBJCONT1"), s).not()),
        )
        .then(lit("not_fixed_object"))
        .when(headon.clone().and(col("p_vehno").is_null()))
        .then(lit("partner_unusable"))
        .when(headon.clone().and(contact.not()))
        .then(lit("not_head_on"))
        .when(headon.clone().and(col("p_class").is_null()))
        .then(lit("partner_body_type"))
        .when(headon.and(partner_frontal.not()))
        .then(lit("partner_not_frontal"))
        .otherwise(null_str());
    Ok(veh
        .lazy()
        .join(
            pairs,
            cols(&VEHICLE),
            cols(&VEHICLE),
            JoinArgs::new(JoinType::Left),
        )
        .with_columns([rule.alias("veh_rule")])
        .select([
            col("year"),
            col("PSU"),
            col("CASENO"),
            col("VEHNO"),
            col("veh_rule"),
            when(single)
                .then(lit("single"))
                .otherwise(lit("headon"))
                .alias("mode"),
            col("class").alias("vehicle"),
            when(col("n_veh").eq(lit(1)))
                .then(lit("none"))
                .otherwise(col("p_class"))
                .alias("partner"),
            col("DVTOTAL"),
            col("DVEST"),
            col("EXTENT1"),
            col(missing_column("DVTOTAL")),
            col(missing_column("DVEST")),
            col(fault_column("DVTOTAL").as_str()).alias(VEH_FAULT_DVTOTAL),
            col(fault_column("DVEST").as_str()).alias(VEH_FAULT_DVEST),
        ])
        .collect()?)
}

/// The in-scope occupants (OA rows kept) in the subset's columns, sorted by key.
fn occupant_frame(
    oa_all: DataFrame,
    s: &SubsetSettings,
    missing: &super::sas::MissingTable,
) -> Result<DataFrame, CdsError> {
    Ok(oa_all
        .lazy()
        .filter(col("status").eq(lit(super::ledger::KEPT)))
        .select(
            [
                col("year"),
                col("PSU").alias("psu"),
                col("CASENO").alias("caseno"),
                col("VEHNO").alias("vehno"),
                col("OCCNO").alias("occno"),
                col("RATWGT").alias("ratwgt"),
                col("mode"),
                col("vehicle"),
                col("partner"),
                subset::seat_expr(col("SEATPOS"), s).alias("seat"),
                subset::belt_expr(col("MANUSE"), s).alias("belt"),
                subset::airbag_expr(col("BAGAVAIL"), s).alias("airbag"),
                col("DVTOTAL").alias("delta_v_kph"),
                subset::dv_band_expr(col("DVEST")).alias("dv_est_band"),
                col("HEIGHT").cast(DataType::Float64).alias("height_cm"),
                subset::sex_expr(col("SEX")).alias("sex"),
                col("AGE").alias("age"),
                subset::mais_expr(col("MAIS")).alias("mais"),
                subset::fatal_expr(col("DEATH")).alias("fatal"),
                subset::extent_expr(col("EXTENT1")).alias("crush_extent"),
                col("STRATIF").alias("stratif"),
            ]
            .into_iter()
            .chain(super::sas::missing::occupant_missing_exprs(
                missing,
                &|var: &str| match var {
                    "DVTOTAL" => VEH_FAULT_DVTOTAL.to_string(),
                    "DVEST" => VEH_FAULT_DVEST.to_string(),
                    v => fault_column(v),
                },
            ))
            .collect::<Vec<_>>(),
        )
        .sort(
            ["year", "psu", "caseno", "vehno", "occno"],
            SortMultipleOptions::default(),
        )
        .collect()?)
}
