//! The synthetic sample: GV / VE / OA tables in the real CSV export layout (leading unnamed
//! index column, quoted text, `NA` missing values, DOF1 offsets, MAIS 7, unknown heights), drawn
//! from shares measured on the real 2005–2011 data ([`targets`]). It lets a fresh clone run the
//! whole pipeline; it is a demonstration, never a test oracle.
//!
//! Cases are drawn by type (single-vehicle frontal fixed-object, other single-vehicle, head-on,
//! other two-vehicle, three or more vehicles) so the in-scope crashes keep their real share;
//! within a case, vehicles and occupants are drawn from the measured marginal shares (MAIS
//! conditional on the vehicle's delta-V band). The same seed gives the same files.

pub mod targets;

use chacha20::rand_core::SeedableRng;
use chacha20::ChaCha8Rng;
use rand_distr::weighted::WeightedIndex;
use rand_distr::{Bernoulli, Distribution, Normal, Uniform};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub use targets::{SynthTargets, LATE_FROM};

use super::codebook as cb;
use super::CdsError;
use targets::{dv_band, OccupantShares, Shares, AGE_BINS};

/// Settings of the synthetic sample (`fsm synth`).
#[derive(Debug, Clone)]
pub struct SynthSettings {
    /// Cases per accident year.
    pub cases_per_year: usize,
    pub seed: u64,
    /// Target shares; `None` uses the embedded `pipelines/tables/synth-targets.toml`.
    pub targets: Option<PathBuf>,
}

impl Default for SynthSettings {
    fn default() -> Self {
        SynthSettings {
            cases_per_year: 3000,
            seed: 1,
            targets: None,
        }
    }
}

fn invalid(what: &str, e: impl std::fmt::Display) -> CdsError {
    CdsError::Settings(format!("synthetic sample targets: {what}: {e}"))
}

/// Categorical sampling over a share table (keys in sorted order, so draws are reproducible).
struct Pick {
    keys: Vec<String>,
    /// `None` for a table without a positive share: its draws are `NA`.
    index: Option<WeightedIndex<f64>>,
}

impl Pick {
    fn new(s: &Shares) -> Self {
        Pick {
            keys: s.keys().cloned().collect(),
            index: WeightedIndex::new(s.values().copied()).ok(),
        }
    }
    fn draw<'a>(&'a self, rng: &mut ChaCha8Rng) -> &'a str {
        self.index
            .as_ref()
            .map_or("NA", |w| self.keys[w.sample(rng)].as_str())
    }
}

/// A pick per key of a table of share tables.
fn picks(by: &BTreeMap<String, Shares>) -> BTreeMap<String, Pick> {
    by.iter().map(|(k, v)| (k.clone(), Pick::new(v))).collect()
}

/// The pick of `key`, else of `unknown`; `NA` when neither is there.
fn draw_by<'a>(by: &'a BTreeMap<String, Pick>, key: &str, rng: &mut ChaCha8Rng) -> &'a str {
    by.get(key)
        .or_else(|| by.get("unknown"))
        .map_or("NA", |p| p.draw(rng))
}

fn normal(what: &str, mean: f64, sd: f64) -> Result<Normal<f64>, CdsError> {
    Normal::new(mean, sd).map_err(|e| invalid(what, e))
}

fn share(what: &str, p: f64) -> Result<Bernoulli, CdsError> {
    Bernoulli::new(p).map_err(|e| invalid(what, e))
}

/// A uniform draw from `lo..=hi`.
fn uniform(rng: &mut ChaCha8Rng, lo: i32, hi: i32) -> Result<i32, CdsError> {
    Ok(Uniform::new_inclusive(lo, hi)
        .map_err(|e| invalid(&format!("range {lo}-{hi}"), e))?
        .sample(rng))
}

fn count(token: &str) -> usize {
    token.trim_end_matches('+').parse().unwrap_or(0)
}

struct OccPicks {
    first: Pick,
    other: Pick,
    age: Pick,
    sex: Pick,
    manuse: Pick,
    bag: Pick,
    mais: BTreeMap<String, Pick>,
    death: BTreeMap<String, Pick>,
    height_missing: Bernoulli,
}

impl OccPicks {
    fn new(s: &OccupantShares) -> Result<Self, CdsError> {
        Ok(OccPicks {
            first: Pick::new(&s.seatpos_first),
            other: Pick::new(&s.seatpos_other),
            age: Pick::new(&s.age),
            sex: Pick::new(&s.sex),
            manuse: Pick::new(&s.manuse),
            bag: Pick::new(&s.bagavail),
            mais: picks(&s.mais_by_dv_band),
            death: picks(&s.death_by_mais),
            height_missing: share("height_missing", s.height_missing)?,
        })
    }
}

/// Column layout of the three files (a subset of the real columns, in the exports' style).
const GV_HEADER: &str =
    "\"\",\"BODYTYPE\",\"CASEID\",\"CASENO\",\"DVEST\",\"DVTOTAL\",\"PSU\",\"RATWGT\",\"VEHNO\"";
const VE_HEADER: &str =
    "\"\",\"CASEID\",\"CASENO\",\"DOF1\",\"EXTENT1\",\"GAD1\",\"OBJCONT1\",\"PSU\",\"RATWGT\",\"VEHNO\"";
const OA_HEADER: &str = "\"\",\"AGE\",\"BAGAVAIL\",\"CASEID\",\"CASENO\",\"DEATH\",\"HEIGHT\",\"MAIS\",\"MANUSE\",\"OCCNO\",\"PSU\",\"RATWGT\",\"SEATPOS\",\"SEX\",\"VEHNO\"";

fn quoted(token: &str) -> String {
    if token == "NA" {
        token.to_string()
    } else {
        format!("\"{token}\"")
    }
}

/// Everything one accident year's draws read: the share tables as picks and the measured
/// distributions.
struct YearDraws {
    case: Pick,
    multi: Pick,
    psu: Pick,
    body: Pick,
    dof_frontal: Pick,
    extent: BTreeMap<String, Pick>,
    gad_other: Pick,
    dof_other: Pick,
    fixed: Pick,
    single_other: Pick,
    multi_nonvehicle: Pick,
    dvest: Pick,
    occupants: Pick,
    occ: OccPicks,
    ratwgt_ln: Normal<f64>,
    dvtotal_ln: Normal<f64>,
    height_male: Normal<f64>,
    height_female: Normal<f64>,
    dvtotal_present: Bernoulli,
    no_exterior_other: Bernoulli,
    is_vehicle: Bernoulli,
    two_other_frontal: Bernoulli,
}

/// The share of vehicles of the out-of-scope case types without a VE row. Vehicles of the
/// in-scope case types always have one (their type says how they crashed); the others miss it
/// more often so that the overall share is the measured one.
fn no_exterior_other(t: &SynthTargets) -> f64 {
    let mean_multi: f64 = t
        .multi_vehicles
        .iter()
        .map(|(k, v)| count(k).max(3) as f64 * v)
        .sum::<f64>()
        / t.multi_vehicles
            .values()
            .sum::<f64>()
            .max(f64::MIN_POSITIVE);
    let share = |k: &str| t.case_type.get(k).copied().unwrap_or(0.0);
    let in_scope_vehicles = share("single_frontal_fixed") + 2.0 * share("headon");
    let all_vehicles = share("single_frontal_fixed")
        + share("single_other")
        + 2.0 * (share("headon") + share("two_other"))
        + mean_multi * share("multi");
    (t.no_exterior / (1.0 - in_scope_vehicles / all_vehicles.max(f64::MIN_POSITIVE))).min(1.0)
}

/// The three tables of a year being written, with their row counters.
struct Tables {
    gv: String,
    ve: String,
    oa: String,
    ng: usize,
    nv: usize,
    no: usize,
}

/// A case as its rows write it.
struct Case {
    psu: String,
    caseno: u32,
    caseid: String,
    weight: f64,
    ctype: String,
    n_veh: usize,
}

/// What the first vehicle of a two-vehicle "other" case drew, so that the second does not form
/// a head-on by chance.
#[derive(Default)]
struct FirstVehicle {
    frontal: bool,
    contacts_vehicle: bool,
}

impl YearDraws {
    fn new(t: &SynthTargets, year: u16) -> Result<Self, CdsError> {
        Ok(YearDraws {
            case: Pick::new(&t.case_type),
            multi: Pick::new(&t.multi_vehicles),
            psu: Pick::new(&t.psu),
            body: Pick::new(&t.bodytype),
            dof_frontal: Pick::new(&t.dof1_frontal),
            extent: picks(&t.extent_by_dv_band),
            gad_other: Pick::new(&t.gad1_other),
            dof_other: Pick::new(&t.dof1_other),
            fixed: Pick::new(&t.objcont1_fixed),
            single_other: Pick::new(&t.objcont1_single_other),
            multi_nonvehicle: Pick::new(&t.objcont1_multi_nonvehicle),
            dvest: Pick::new(&t.dvest_without_dvtotal),
            occupants: Pick::new(&t.occupants_per_vehicle),
            occ: OccPicks::new(if i32::from(year) >= LATE_FROM {
                &t.late
            } else {
                &t.early
            })?,
            ratwgt_ln: normal("ratwgt_ln", t.ratwgt_ln_mean, t.ratwgt_ln_sd)?,
            dvtotal_ln: normal("dvtotal_ln", t.dvtotal_ln_mean, t.dvtotal_ln_sd)?,
            height_male: normal("height_male", t.height_male_mean, t.height_male_sd)?,
            height_female: normal("height_female", t.height_female_mean, t.height_female_sd)?,
            dvtotal_present: share("dvtotal_present", t.dvtotal_present)?,
            no_exterior_other: share("no_exterior (other case types)", no_exterior_other(t))?,
            is_vehicle: share("objcont1_is_vehicle", t.objcont1_is_vehicle)?,
            two_other_frontal: share("two_other_frontal", t.two_other_frontal)?,
        })
    }

    fn case(&self, rng: &mut ChaCha8Rng, next_case: &mut BTreeMap<String, u32>) -> Case {
        let psu = self.psu.draw(rng).to_string();
        let caseno = {
            let c = next_case.entry(psu.clone()).or_insert(0);
            *c += 1;
            *c
        };
        let weight = self.ratwgt_ln.sample(rng).exp();
        let ctype = self.case.draw(rng).to_string();
        let n_veh = match ctype.as_str() {
            "single_frontal_fixed" | "single_other" => 1,
            "headon" | "two_other" => 2,
            _ => count(self.multi.draw(rng)).max(3),
        };
        Case {
            caseid: format!("{caseno:>3}S"),
            psu,
            caseno,
            weight,
            ctype,
            n_veh,
        }
    }

    /// Vehicle `v` of `case`: its GV row, its VE row when it has one, and its occupants.
    fn vehicle(
        &self,
        rng: &mut ChaCha8Rng,
        out: &mut Tables,
        case: &Case,
        v: usize,
        first: &mut FirstVehicle,
    ) -> Result<(), CdsError> {
        let body = self.body.draw(rng);
        let (dvtotal, dvest) = if self.dvtotal_present.sample(rng) {
            let dv = self
                .dvtotal_ln
                .sample(rng)
                .exp()
                .round()
                .clamp(*cb::DVTOTAL_RANGE_KPH.start(), *cb::DVTOTAL_RANGE_KPH.end());
            (Some(dv), cb::DVEST_CODED.to_string())
        } else {
            (None, self.dvest.draw(rng).to_string())
        };
        let Case {
            caseid,
            caseno,
            psu,
            weight: w,
            ..
        } = case;
        out.ng += 1;
        let _ = writeln!(
            out.gv,
            "\"{}\",{body},{},{caseno},{dvest},{},{psu},{w:.3},{v}",
            out.ng,
            quoted(caseid),
            dvtotal.map_or("NA".to_string(), |d| format!("{d}")),
        );
        let in_scope_type = matches!(case.ctype.as_str(), "single_frontal_fixed" | "headon");
        // Out-of-scope vehicles may have no VE row (not inspected).
        if in_scope_type || !self.no_exterior_other.sample(rng) {
            let (gad, dof, obj) = self.exterior(rng, case, v, first)?;
            let extent = draw_by(&self.extent, dv_band(dvtotal), rng);
            out.nv += 1;
            let _ = writeln!(
                out.ve,
                "\"{}\",{},{caseno},{dof},{extent},{},{obj},{psu},{w:.3},{v}",
                out.nv,
                quoted(caseid),
                quoted(&gad),
            );
        }
        let band = dv_band(dvtotal);
        for o in 1..=count(self.occupants.draw(rng)) {
            self.occupant(rng, out, case, v, o, band)?;
        }
        Ok(())
    }

    /// GAD1, DOF1 and OBJCONT1 of vehicle `v`'s VE row, as its case type says it crashed.
    fn exterior(
        &self,
        rng: &mut ChaCha8Rng,
        case: &Case,
        v: usize,
        first: &mut FirstVehicle,
    ) -> Result<(String, String, String), CdsError> {
        let frontal_dof = |rng: &mut ChaCha8Rng| self.dof_frontal.draw(rng).to_string();
        Ok(match case.ctype.as_str() {
            "single_frontal_fixed" => (
                "F".to_string(),
                frontal_dof(rng),
                self.fixed.draw(rng).to_string(),
            ),
            "single_other" => {
                let (g, d) = self.non_frontal(rng);
                (g, d, self.single_other.draw(rng).to_string())
            }
            "headon" => ("F".to_string(), frontal_dof(rng), (3 - v).to_string()),
            _ => {
                let is_vehicle = self.is_vehicle.sample(rng);
                let obj = if is_vehicle {
                    // another vehicle of the case
                    let o = uniform(rng, 1, case.n_veh as i32 - 1)?;
                    (if o >= v as i32 { o + 1 } else { o }).to_string()
                } else {
                    self.multi_nonvehicle.draw(rng).to_string()
                };
                let mut frontal = self.two_other_frontal.sample(rng);
                // Keep two-vehicle "other" cases from forming a head-on by chance.
                if case.n_veh == 2
                    && v == 2
                    && frontal
                    && first.frontal
                    && first.contacts_vehicle
                    && is_vehicle
                {
                    frontal = false;
                }
                if v == 1 {
                    *first = FirstVehicle {
                        frontal,
                        contacts_vehicle: is_vehicle,
                    };
                }
                if frontal {
                    ("F".to_string(), frontal_dof(rng), obj)
                } else {
                    let (g, d) = self.non_frontal(rng);
                    (g, d, obj)
                }
            }
        })
    }

    /// GAD1 and DOF1 of a non-frontal impact.
    fn non_frontal(&self, rng: &mut ChaCha8Rng) -> (String, String) {
        loop {
            let g = self.gad_other.draw(rng).to_string();
            let d = self.dof_other.draw(rng).to_string();
            // A draw that happens to be frontal would change the case type.
            if !(g == "F" && matches!(d.parse::<i32>().map(|d| d % 20), Ok(11 | 12 | 1))) {
                break (g, d);
            }
        }
    }

    /// Occupant `o` of vehicle `v` (of delta-V band `band`): its OA row.
    fn occupant(
        &self,
        rng: &mut ChaCha8Rng,
        out: &mut Tables,
        case: &Case,
        v: usize,
        o: usize,
        band: &str,
    ) -> Result<(), CdsError> {
        let occ = &self.occ;
        let seat = if o == 1 {
            occ.first.draw(rng)
        } else {
            occ.other.draw(rng)
        };
        let age = match occ.age.draw(rng) {
            "NA" => "NA".to_string(),
            bin => {
                let (lo, hi) = bin
                    .split_once('-')
                    .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
                    .unwrap_or(AGE_BINS[2]);
                uniform(rng, lo, hi)?.to_string()
            }
        };
        let sex = occ.sex.draw(rng);
        let height = if occ.height_missing.sample(rng) {
            "NA".to_string()
        } else {
            let stature = if sex == "1" || sex == "NA" {
                &self.height_male
            } else {
                &self.height_female
            };
            let lo = f64::from(*cb::HEIGHT_RANGE_CM.start());
            let hi = f64::from(*cb::HEIGHT_RANGE_CM.end());
            format!("{}", stature.sample(rng).round().clamp(lo, hi))
        };
        let mais = draw_by(&occ.mais, band, rng);
        // The measured shares collapse the time-to-death codes 1–95 to `fatal`; the sample
        // writes them as code 1.
        let death = match occ.death.get(mais).map_or("NA", |p| p.draw(rng)) {
            "fatal" => "1",
            d => d,
        };
        let Case {
            caseid,
            caseno,
            psu,
            weight: w,
            ..
        } = case;
        out.no += 1;
        let _ = writeln!(
            out.oa,
            "\"{}\",{age},{},{},{caseno},{death},{height},{mais},{},{o},{psu},{w:.3},{seat},{sex},{v}",
            out.no,
            occ.bag.draw(rng),
            quoted(caseid),
            occ.manuse.draw(rng),
        );
        Ok(())
    }
}

/// The three CSV texts of one accident year.
fn generate_year(t: &SynthTargets, year: u16, s: &SynthSettings) -> Result<[String; 3], CdsError> {
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed.wrapping_mul(10_007) ^ u64::from(year));
    let draws = YearDraws::new(t, year)?;
    let mut out = Tables {
        gv: format!("{GV_HEADER}\n"),
        ve: format!("{VE_HEADER}\n"),
        oa: format!("{OA_HEADER}\n"),
        ng: 0,
        nv: 0,
        no: 0,
    };
    let mut next_case: BTreeMap<String, u32> = BTreeMap::new();
    for _ in 0..s.cases_per_year {
        let case = draws.case(&mut rng, &mut next_case);
        let mut first = FirstVehicle::default();
        for v in 1..=case.n_veh {
            draws.vehicle(&mut rng, &mut out, &case, v, &mut first)?;
        }
    }
    Ok([out.gv, out.ve, out.oa])
}
/// Write the synthetic sample (`gvYYYY.csv`, `veYYYY.csv`, `oaYYYY.csv`) into `dir`.
pub fn synthesize_sample(dir: &Path, years: &[u16], s: &SynthSettings) -> Result<(), CdsError> {
    let t = match &s.targets {
        None => SynthTargets::embedded()?,
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| CdsError::io(p, e))?;
            toml::from_str(&text)
                .map_err(|e| CdsError::Settings(format!("{}: {e}", p.display())))?
        }
    };
    std::fs::create_dir_all(dir).map_err(|e| CdsError::io(dir, e))?;
    let mut set = crate::table::OutputSet::new();
    for &year in years {
        let [gv, ve, oa] = generate_year(&t, year, s)?;
        for (name, text) in [("gv", gv), ("ve", ve), ("oa", oa)] {
            let path = dir.join(format!("{name}{year}.csv"));
            set.bytes(&path, text.as_bytes()).map_err(CdsError::Write)?;
        }
    }
    // Runs on this folder say so in their report and summary.
    set.bytes(dir.join(SYNTHETIC_MARKER), SYNTHETIC_NOTE.as_bytes())
        .map_err(CdsError::Write)?;
    set.commit().map_err(CdsError::Write)?;
    Ok(())
}

/// The file `fsm synth` leaves in the sample's folder: a run reading it is labelled synthetic.
pub const SYNTHETIC_MARKER: &str = "SYNTHETIC.txt";
const SYNTHETIC_NOTE: &str =
    "This folder holds a synthetic sample written by `fsm synth`: NASS CDS \
layout, values drawn from published marginal shares. It is not NASS CDS data; reports of runs on \
it are labelled synthetic.\n";
