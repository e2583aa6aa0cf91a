//! The shares the synthetic sample reproduces, and their measurement from real tables.
//!
//! `pipelines/tables/synth-targets.toml` is the output of [`measure`] on the shared NASS CDS
//! accident years 2005–2011 (`fsm synth --measure DIR --years 2005-2011`); a real-data test
//! re-measures it. Shares are unweighted row shares keyed by the value as written in the CSV
//! (`NA` for missing), so the generator writes exactly those tokens.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use crate::cds::codebook::{self as cb, ClockDirection, DamageArea};
use crate::cds::read::{find_files, TableKind};
use crate::cds::CdsError;
use polars::prelude::*;

/// Value → share (summing to 1).
pub type Shares = BTreeMap<String, f64>;

/// Occupant-table shares of one period (collection rules changed in 2009).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OccupantShares {
    pub seatpos_first: Shares,
    pub(crate) seatpos_other: Shares,
    pub age: Shares,
    pub(crate) sex: Shares,
    pub height_missing: f64,
    pub manuse: Shares,
    pub bagavail: Shares,
    /// MAIS by delta-V band of the vehicle (`lt25`, `25-39`, `40-54`, `ge55`, `unknown`).
    pub mais_by_dv_band: BTreeMap<String, Shares>,
    /// OA.DEATH by MAIS (token as written: `0`, `fatal` for the time-to-death codes 1–95,
    /// `96`, `99`, `NA`).
    pub(crate) death_by_mais: BTreeMap<String, Shares>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthTargets {
    pub(crate) source: String,
    pub(crate) years: String,
    /// Case types: `single_frontal_fixed`, `single_other`, `headon`, `two_other`, `multi`.
    pub case_type: Shares,
    /// Vehicles per case among `multi` cases.
    pub(crate) multi_vehicles: Shares,
    pub(crate) psu: Shares,
    pub bodytype: Shares,
    /// Share of GV vehicles without a VE row.
    pub no_exterior: f64,
    /// DOF1 codes of frontal vehicles (GAD1 F, DOF1 mod 20 ∈ {11, 12, 1}).
    pub dof1_frontal: Shares,
    /// GAD1 and DOF1 of the other VE rows.
    pub(crate) gad1_other: Shares,
    pub(crate) dof1_other: Shares,
    /// Share of vehicles of two-vehicle non-head-on cases that are frontal.
    pub(crate) two_other_frontal: f64,
    /// Share of vehicles of multi-vehicle non-head-on cases whose OBJCONT1 is another vehicle.
    pub(crate) objcont1_is_vehicle: f64,
    pub(crate) objcont1_fixed: Shares,
    pub(crate) objcont1_single_other: Shares,
    pub(crate) objcont1_multi_nonvehicle: Shares,
    pub dvtotal_present: f64,
    pub dvtotal_ln_mean: f64,
    pub(crate) dvtotal_ln_sd: f64,
    pub(crate) dvest_without_dvtotal: Shares,
    /// VE.EXTENT1 (CDC extent zone) by delta-V band of the vehicle (as `mais_by_dv_band`).
    pub(crate) extent_by_dv_band: BTreeMap<String, Shares>,
    pub ratwgt_ln_mean: f64,
    pub ratwgt_ln_sd: f64,
    pub occupants_per_vehicle: Shares,
    pub height_male_mean: f64,
    pub(crate) height_male_sd: f64,
    pub height_female_mean: f64,
    pub(crate) height_female_sd: f64,
    /// Accident years 2005–2008, and 2009 on (injury data only for vehicles up to 9 years old).
    pub early: OccupantShares,
    pub late: OccupantShares,
}

/// First year of the `late` period.
pub const LATE_FROM: i32 = cb::OA_DATA_LIMITED_FROM as i32;

impl SynthTargets {
    /// The measured targets embedded in the binary.
    pub fn embedded() -> Result<Self, CdsError> {
        toml::from_str(include_str!("../../../pipelines/tables/synth-targets.toml"))
            .map_err(|e| CdsError::Settings(format!("synth-targets.toml: {e}")))
    }
}

struct Counter(HashMap<String, f64>);

impl Counter {
    fn new() -> Self {
        Counter(HashMap::new())
    }
    fn add(&mut self, k: impl Into<String>) {
        *self.0.entry(k.into()).or_insert(0.0) += 1.0;
    }
    fn shares(&self) -> Shares {
        let n: f64 = self.0.values().sum();
        self.0
            .iter()
            .map(|(k, v)| (k.clone(), round(v / n.max(1.0))))
            .filter(|(_, v)| *v > 0.0)
            .collect()
    }
}

fn round(x: f64) -> f64 {
    (x * 1e5).round() / 1e5
}

fn token<T: ToString>(v: Option<T>) -> String {
    v.map(|v| v.to_string()).unwrap_or_else(|| "NA".into())
}

/// OA.DEATH as the synthetic sample's token: the time-to-death codes collapse to `fatal`.
fn death_token(v: Option<i32>) -> String {
    match v {
        Some(c) if cb::DEATH_FATAL.contains(&c) => "fatal".into(),
        v => token(v),
    }
}

fn ints(df: &DataFrame, c: &str) -> Result<Vec<Option<i32>>, CdsError> {
    Ok(df.column(c)?.i32()?.iter().collect())
}
fn floats(df: &DataFrame, c: &str) -> Result<Vec<Option<f64>>, CdsError> {
    Ok(df.column(c)?.f64()?.iter().collect())
}

fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(2) as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
    (round(m), round(v.sqrt()))
}

/// Age bins the generator samples uniformly within.
pub(crate) const AGE_BINS: &[(i32, i32)] = &[
    (0, 12),
    (13, 19),
    (20, 29),
    (30, 39),
    (40, 49),
    (50, 59),
    (60, 69),
    (70, 79),
    (80, 97),
];

pub(crate) fn age_bin(age: Option<i32>) -> String {
    match age {
        None => "NA".into(),
        Some(a) => AGE_BINS
            .iter()
            .find(|(lo, hi)| (*lo..=*hi).contains(&a))
            .map(|(lo, hi)| format!("{lo}-{hi}"))
            .unwrap_or_else(|| "NA".into()),
    }
}

pub(crate) fn dv_band(dv: Option<f64>) -> &'static str {
    match dv {
        None => "unknown",
        Some(v) if v < 25.0 => "lt25",
        Some(v) if v < 40.0 => "25-39",
        Some(v) if v < 55.0 => "40-54",
        Some(_) => "ge55",
    }
}

fn frontal(gad: Option<&str>, dof: Option<i32>) -> bool {
    DamageArea::decode(gad) == Ok(DamageArea::Front)
        && matches!(ClockDirection::decode(dof), Ok(ClockDirection::Clock(h)) if [11, 12, 1].contains(&h))
}

type Veh = (i32, i32, i32, i32);

/// The vehicle key of every row of `df` (a missing part reads 0).
fn vehicle_keys(df: &DataFrame) -> Result<Vec<Veh>, CdsError> {
    let (y, p, c, n) = (
        ints(df, "year")?,
        ints(df, "PSU")?,
        ints(df, "CASENO")?,
        ints(df, "VEHNO")?,
    );
    Ok((0..y.len())
        .map(|i| {
            (
                y[i].unwrap_or(0),
                p[i].unwrap_or(0),
                c[i].unwrap_or(0),
                n[i].unwrap_or(0),
            )
        })
        .collect())
}

/// The GV and VE counts: exteriors, delta-V, weights, and each vehicle's delta-V band.
struct VehicleCounts {
    /// Each VE vehicle's frontal flag and OBJCONT1.
    exterior: HashMap<Veh, (bool, Option<i32>)>,
    /// The VEHNOs of each case.
    cases: HashMap<(i32, i32, i32), Vec<i32>>,
    band_of: HashMap<Veh, &'static str>,
    dof_f: Counter,
    gad_o: Counter,
    dof_o: Counter,
    body: Counter,
    psu: Counter,
    dvest: Counter,
    extent_by_band: BTreeMap<String, Counter>,
    no_ext: f64,
    dv_present: f64,
    ln_dv: Vec<f64>,
    ln_w: Vec<f64>,
    n_gv: f64,
}

fn count_vehicles(gv: &DataFrame, ve: &DataFrame) -> Result<VehicleCounts, CdsError> {
    let gk = vehicle_keys(gv)?;
    let gp = ints(gv, "PSU")?;
    let (gb, gdv, gde, gw) = (
        ints(gv, "BODYTYPE")?,
        floats(gv, "DVTOTAL")?,
        ints(gv, "DVEST")?,
        floats(gv, "RATWGT")?,
    );
    let vk = vehicle_keys(ve)?;
    let gad: Vec<Option<String>> = ve
        .column("GAD1")?
        .str()?
        .iter()
        .map(|v| v.map(str::to_string))
        .collect();
    let (dof, obj) = (ints(ve, "DOF1")?, ints(ve, "OBJCONT1")?);
    let extent = ints(ve, "EXTENT1")?;
    let mut exterior: HashMap<Veh, (bool, Option<i32>)> = HashMap::new();
    let (mut dof_f, mut gad_o, mut dof_o) = (Counter::new(), Counter::new(), Counter::new());
    for (i, k) in vk.iter().enumerate() {
        let f = frontal(gad[i].as_deref(), dof[i]);
        if f {
            dof_f.add(token(dof[i]));
        } else {
            gad_o.add(gad[i].clone().unwrap_or_else(|| "NA".into()));
            dof_o.add(token(dof[i]));
        }
        exterior.insert(*k, (f, obj[i]));
    }
    let mut cases: HashMap<(i32, i32, i32), Vec<i32>> = HashMap::new();
    let (mut body, mut psu, mut dvest) = (Counter::new(), Counter::new(), Counter::new());
    let (mut no_ext, mut dv_present, mut ln_dv, mut ln_w) = (0.0, 0.0, Vec::new(), Vec::new());
    let mut band_of: HashMap<Veh, &'static str> = HashMap::new();
    for (i, &k) in gk.iter().enumerate() {
        cases.entry((k.0, k.1, k.2)).or_default().push(k.3);
        body.add(token(gb[i]));
        if !exterior.contains_key(&k) {
            no_ext += 1.0;
        }
        match gdv[i] {
            Some(v) => {
                dv_present += 1.0;
                if v > 0.0 {
                    ln_dv.push(v.ln());
                }
            }
            None => dvest.add(token(gde[i])),
        }
        band_of.insert(k, dv_band(gdv[i]));
    }
    let mut extent_by_band: BTreeMap<String, Counter> = BTreeMap::new();
    for (k, e) in vk.iter().zip(&extent) {
        let band = band_of.get(k).copied().unwrap_or("unknown");
        extent_by_band
            .entry(band.to_string())
            .or_insert_with(Counter::new)
            .add(token(*e));
    }
    let mut seen_case = std::collections::HashSet::new();
    for (i, k) in gk.iter().enumerate() {
        if seen_case.insert((k.0, k.1, k.2)) {
            psu.add(token(gp[i]));
            if let Some(w) = gw[i].filter(|w| *w > 0.0) {
                ln_w.push(w.ln());
            }
        }
    }
    Ok(VehicleCounts {
        exterior,
        cases,
        band_of,
        dof_f,
        gad_o,
        dof_o,
        body,
        psu,
        dvest,
        extent_by_band,
        no_ext,
        dv_present,
        ln_dv,
        ln_w,
        n_gv: gk.len().max(1) as f64,
    })
}

/// The case-type counts.
struct CaseCounts {
    ctype: Counter,
    multi: Counter,
    fixed: Counter,
    single_other: Counter,
    multi_nonveh: Counter,
    two_frontal: f64,
    two_n: f64,
    is_veh: f64,
    multi_n: f64,
}

fn count_cases(v: &VehicleCounts) -> CaseCounts {
    let exterior = &v.exterior;
    let (mut ctype, mut multi) = (Counter::new(), Counter::new());
    let (mut fixed, mut single_other, mut multi_nonveh) =
        (Counter::new(), Counter::new(), Counter::new());
    let (mut two_frontal, mut two_n, mut is_veh, mut multi_n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let fixed_range = cb::OBJCONT_FIXED;
    for (c, vehs) in &v.cases {
        let ext = |v: i32| exterior.get(&(c.0, c.1, c.2, v)).copied();
        match vehs.as_slice() {
            [v] => match ext(*v) {
                Some((true, Some(o))) if fixed_range.contains(&o) => {
                    ctype.add("single_frontal_fixed");
                    fixed.add(o.to_string());
                }
                other => {
                    ctype.add("single_other");
                    single_other.add(token(other.and_then(|e| e.1)));
                }
            },
            _ => {
                let headon = if let [a, b] = vehs.as_slice() {
                    matches!((ext(*a), ext(*b)), (Some((true, Some(oa))), Some((true, Some(ob)))) if oa == *b && ob == *a)
                } else {
                    false
                };
                if headon {
                    ctype.add("headon");
                    continue;
                }
                if vehs.len() == 2 {
                    ctype.add("two_other");
                } else {
                    ctype.add("multi");
                    multi.add(if vehs.len() >= 5 {
                        "5+".to_string()
                    } else {
                        vehs.len().to_string()
                    });
                }
                for v in vehs {
                    if let Some((f, o)) = ext(*v) {
                        if vehs.len() == 2 {
                            two_n += 1.0;
                            if f {
                                two_frontal += 1.0;
                            }
                        }
                        multi_n += 1.0;
                        match o {
                            Some(o) if cb::OBJCONT_VEHICLE.contains(&o) => is_veh += 1.0,
                            o => multi_nonveh.add(token(o)),
                        }
                    }
                }
            }
        }
    }
    CaseCounts {
        ctype,
        multi,
        fixed,
        single_other,
        multi_nonveh,
        two_frontal,
        two_n,
        is_veh,
        multi_n,
    }
}

/// The occupant counts of one period.
struct Acc {
    first: Counter,
    other: Counter,
    age: Counter,
    sex: Counter,
    h_missing: f64,
    n: f64,
    manuse: Counter,
    bag: Counter,
    mais: BTreeMap<String, Counter>,
    death: BTreeMap<String, Counter>,
}

impl Acc {
    fn new() -> Self {
        Acc {
            first: Counter::new(),
            other: Counter::new(),
            age: Counter::new(),
            sex: Counter::new(),
            h_missing: 0.0,
            n: 0.0,
            manuse: Counter::new(),
            bag: Counter::new(),
            mais: BTreeMap::new(),
            death: BTreeMap::new(),
        }
    }

    fn finish(&self) -> OccupantShares {
        OccupantShares {
            seatpos_first: self.first.shares(),
            seatpos_other: self.other.shares(),
            age: self.age.shares(),
            sex: self.sex.shares(),
            height_missing: round(self.h_missing / self.n.max(1.0)),
            manuse: self.manuse.shares(),
            bagavail: self.bag.shares(),
            mais_by_dv_band: self
                .mais
                .iter()
                .map(|(k, c)| (k.clone(), c.shares()))
                .collect(),
            death_by_mais: self
                .death
                .iter()
                .map(|(k, c)| (k.clone(), c.shares()))
                .collect(),
        }
    }
}

/// The OA counts: both periods, statures (13 and older) by sex, occupants per GV vehicle.
struct OccupantCounts {
    early: Acc,
    late: Acc,
    hm: Vec<f64>,
    hf: Vec<f64>,
    occ_per: Counter,
}

fn count_occupants(
    oa: &DataFrame,
    gv: &DataFrame,
    band_of: &HashMap<Veh, &'static str>,
) -> Result<OccupantCounts, CdsError> {
    let ok = vehicle_keys(oa)?;
    let (occno, seat, age, sex) = (
        ints(oa, "OCCNO")?,
        ints(oa, "SEATPOS")?,
        ints(oa, "AGE")?,
        ints(oa, "SEX")?,
    );
    let (height, manuse, bag, mais) = (
        ints(oa, "HEIGHT")?,
        ints(oa, "MANUSE")?,
        ints(oa, "BAGAVAIL")?,
        ints(oa, "MAIS")?,
    );
    let death = ints(oa, "DEATH")?;
    let mut per_vehicle: HashMap<Veh, usize> = HashMap::new();
    let (mut early, mut late) = (Acc::new(), Acc::new());
    let (mut hm, mut hf) = (Vec::new(), Vec::new());
    for (i, &k) in ok.iter().enumerate() {
        *per_vehicle.entry(k).or_default() += 1;
        let a = if k.0 >= LATE_FROM {
            &mut late
        } else {
            &mut early
        };
        if occno[i] == Some(1) {
            a.first.add(token(seat[i]));
        } else {
            a.other.add(token(seat[i]));
        }
        a.age.add(age_bin(age[i]));
        a.sex.add(token(sex[i]));
        a.n += 1.0;
        match height[i] {
            None => a.h_missing += 1.0,
            // Stature targets are those of occupants 13 and older (the subset's population).
            Some(_) if age[i].is_none_or(|a| a < 13) => {}
            Some(h) => match sex[i] {
                Some(1) => hm.push(f64::from(h)),
                Some(_) => hf.push(f64::from(h)),
                None => {}
            },
        }
        a.manuse.add(token(manuse[i]));
        a.bag.add(token(bag[i]));
        let band = band_of.get(&k).copied().unwrap_or("unknown");
        a.mais
            .entry(band.to_string())
            .or_insert_with(Counter::new)
            .add(token(mais[i]));
        a.death
            .entry(token(mais[i]))
            .or_insert_with(Counter::new)
            .add(death_token(death[i]));
    }
    let mut occ_per = Counter::new();
    for kk in vehicle_keys(gv)? {
        let n = per_vehicle.get(&kk).copied().unwrap_or(0);
        occ_per.add(if n >= 6 {
            "6+".to_string()
        } else {
            n.to_string()
        });
    }
    Ok(OccupantCounts {
        early,
        late,
        hm,
        hf,
        occ_per,
    })
}

/// Measure the targets on real tables.
pub fn measure(raw_dir: &Path, years: &[u16]) -> Result<SynthTargets, CdsError> {
    let files = find_files(raw_dir, years)?;
    let mut frames: HashMap<TableKind, Vec<DataFrame>> = HashMap::new();
    for f in &files {
        frames
            .entry(f.table)
            .or_default()
            .push(crate::cds::load(f)?);
    }
    let stack = |t: TableKind| -> Result<DataFrame, CdsError> {
        let parts: Vec<LazyFrame> = frames[&t].iter().map(|d| d.clone().lazy()).collect();
        Ok(concat(parts, UnionArgs::default())?.collect()?)
    };
    let (gv, ve, oa) = (
        stack(TableKind::Gv)?,
        stack(TableKind::Ve)?,
        stack(TableKind::Oa)?,
    );
    let v = count_vehicles(&gv, &ve)?;
    let c = count_cases(&v);
    let o = count_occupants(&oa, &gv, &v.band_of)?;
    let (dm, ds) = mean_sd(&v.ln_dv);
    let (wm, ws) = mean_sd(&v.ln_w);
    let (hmm, hms) = mean_sd(&o.hm);
    let (hfm, hfs) = mean_sd(&o.hf);
    Ok(SynthTargets {
        source: format!(
            "NASS CDS GV/VE/OA tables (NHTSA; CSV exports of the SAS files, folder `{}`), \
             measured by `fsm synth --measure`",
            raw_dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        ),
        years: crate::years::Years::new(years.to_vec())
            .map(|y| y.to_string())
            .unwrap_or_default(),
        case_type: c.ctype.shares(),
        multi_vehicles: c.multi.shares(),
        psu: v.psu.shares(),
        bodytype: v.body.shares(),
        no_exterior: round(v.no_ext / v.n_gv),
        dof1_frontal: v.dof_f.shares(),
        gad1_other: v.gad_o.shares(),
        dof1_other: v.dof_o.shares(),
        two_other_frontal: round(c.two_frontal / c.two_n.max(1.0)),
        objcont1_is_vehicle: round(c.is_veh / c.multi_n.max(1.0)),
        objcont1_fixed: c.fixed.shares(),
        objcont1_single_other: c.single_other.shares(),
        objcont1_multi_nonvehicle: c.multi_nonveh.shares(),
        dvtotal_present: round(v.dv_present / v.n_gv),
        dvtotal_ln_mean: dm,
        dvtotal_ln_sd: ds,
        dvest_without_dvtotal: v.dvest.shares(),
        extent_by_dv_band: v
            .extent_by_band
            .iter()
            .map(|(k, c)| (k.clone(), c.shares()))
            .collect(),
        ratwgt_ln_mean: wm,
        ratwgt_ln_sd: ws,
        occupants_per_vehicle: o.occ_per.shares(),
        height_male_mean: hmm,
        height_male_sd: hms,
        height_female_mean: hfm,
        height_female_sd: hfs,
        early: o.early.finish(),
        late: o.late.finish(),
    })
}
