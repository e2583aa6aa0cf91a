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

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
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

/// Categorical sampling over a share table (keys in sorted order, so draws are reproducible).
struct Pick(Vec<(String, f64)>);

impl Pick {
    fn new(s: &Shares) -> Self {
        let total: f64 = s.values().sum();
        let mut acc = 0.0;
        Pick(
            s.iter()
                .map(|(k, v)| {
                    acc += v / total;
                    (k.clone(), acc)
                })
                .collect(),
        )
    }
    fn draw<'a>(&'a self, rng: &mut ChaCha8Rng) -> &'a str {
        let u: f64 = rng.random();
        self.0
            .iter()
            .find(|(_, c)| u < *c)
            .or(self.0.last())
            .map(|(k, _)| k.as_str())
            .unwrap_or("NA")
    }
}

fn normal(rng: &mut ChaCha8Rng, mean: f64, sd: f64) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    mean + sd * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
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
    height_missing: f64,
}

impl OccPicks {
    fn new(s: &OccupantShares) -> Self {
        OccPicks {
            first: Pick::new(&s.seatpos_first),
            other: Pick::new(&s.seatpos_other),
            age: Pick::new(&s.age),
            sex: Pick::new(&s.sex),
            manuse: Pick::new(&s.manuse),
            bag: Pick::new(&s.bagavail),
            mais: s
                .mais_by_dv_band
                .iter()
                .map(|(k, v)| (k.clone(), Pick::new(v)))
                .collect(),
            death: s
                .death_by_mais
                .iter()
                .map(|(k, v)| (k.clone(), Pick::new(v)))
                .collect(),
            height_missing: s.height_missing,
        }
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

/// The three CSV texts of one accident year.
fn generate_year(t: &SynthTargets, year: u16, s: &SynthSettings) -> [String; 3] {
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed.wrapping_mul(10_007) ^ u64::from(year));
    let p_case = Pick::new(&t.case_type);
    let p_multi = Pick::new(&t.multi_vehicles);
    let p_psu = Pick::new(&t.psu);
    let p_body = Pick::new(&t.bodytype);
    let p_dof_f = Pick::new(&t.dof1_frontal);
    let p_extent: BTreeMap<String, Pick> = t
        .extent_by_dv_band
        .iter()
        .map(|(k, v)| (k.clone(), Pick::new(v)))
        .collect();
    let p_gad_o = Pick::new(&t.gad1_other);
    let p_dof_o = Pick::new(&t.dof1_other);
    let p_fixed = Pick::new(&t.objcont1_fixed);
    let p_single_o = Pick::new(&t.objcont1_single_other);
    let p_multi_o = Pick::new(&t.objcont1_multi_nonvehicle);
    let p_dvest = Pick::new(&t.dvest_without_dvtotal);
    let p_occ = Pick::new(&t.occupants_per_vehicle);
    let occ = OccPicks::new(if i32::from(year) >= LATE_FROM {
        &t.late
    } else {
        &t.early
    });
    // Vehicles of the in-scope case types always have a VE row (their type says how they
    // crashed); the others miss it more often so that the overall share is the measured one.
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
    let no_exterior_other =
        (t.no_exterior / (1.0 - in_scope_vehicles / all_vehicles.max(f64::MIN_POSITIVE))).min(1.0);
    let (mut gv, mut ve, mut oa) = (
        format!("{GV_HEADER}\n"),
        format!("{VE_HEADER}\n"),
        format!("{OA_HEADER}\n"),
    );
    let (mut ng, mut nv, mut no) = (0usize, 0usize, 0usize);
    let mut next_case: BTreeMap<String, u32> = BTreeMap::new();

    for _ in 0..s.cases_per_year {
        let psu = p_psu.draw(&mut rng).to_string();
        let caseno = {
            let c = next_case.entry(psu.clone()).or_insert(0);
            *c += 1;
            *c
        };
        let caseid = format!("{caseno:>3}S");
        let w = normal(&mut rng, t.ratwgt_ln_mean, t.ratwgt_ln_sd).exp();
        let ctype = p_case.draw(&mut rng).to_string();
        let n_veh = match ctype.as_str() {
            "single_frontal_fixed" | "single_other" => 1,
            "headon" | "two_other" => 2,
            _ => count(p_multi.draw(&mut rng)).max(3),
        };
        let mut frontal_prev = false;
        let mut contact_prev = false;
        for v in 1..=n_veh {
            let body = p_body.draw(&mut rng).to_string();
            let (dvtotal, dvest) = if rng.random::<f64>() < t.dvtotal_present {
                let dv = normal(&mut rng, t.dvtotal_ln_mean, t.dvtotal_ln_sd)
                    .exp()
                    .round()
                    .clamp(*cb::DVTOTAL_RANGE_KPH.start(), *cb::DVTOTAL_RANGE_KPH.end());
                (Some(dv), cb::DVEST_CODED.to_string())
            } else {
                (None, p_dvest.draw(&mut rng).to_string())
            };
            ng += 1;
            let _ = writeln!(
                gv,
                "\"{ng}\",{body},{},{caseno},{dvest},{},{psu},{w:.3},{v}",
                quoted(&caseid),
                dvtotal.map_or("NA".to_string(), |d| format!("{d}")),
            );

            let in_scope_type = matches!(ctype.as_str(), "single_frontal_fixed" | "headon");
            if !in_scope_type && rng.random::<f64>() < no_exterior_other {
                // No VE row (not inspected).
            } else {
                let other_vehicle = |rng: &mut ChaCha8Rng| {
                    let mut o = rng.random_range(1..=n_veh as i32 - 1);
                    if o >= v as i32 {
                        o += 1;
                    }
                    o.to_string()
                };
                let non_frontal = |rng: &mut ChaCha8Rng| loop {
                    let g = p_gad_o.draw(rng).to_string();
                    let d = p_dof_o.draw(rng).to_string();
                    // A draw that happens to be frontal would change the case type.
                    if !(g == "F" && matches!(d.parse::<i32>().map(|d| d % 20), Ok(11 | 12 | 1))) {
                        break (g, d);
                    }
                };
                let (gad, dof, obj) = match ctype.as_str() {
                    "single_frontal_fixed" => (
                        "F".to_string(),
                        p_dof_f.draw(&mut rng).to_string(),
                        p_fixed.draw(&mut rng).to_string(),
                    ),
                    "single_other" => {
                        let (g, d) = non_frontal(&mut rng);
                        (g, d, p_single_o.draw(&mut rng).to_string())
                    }
                    "headon" => (
                        "F".to_string(),
                        p_dof_f.draw(&mut rng).to_string(),
                        (3 - v).to_string(),
                    ),
                    _ => {
                        let is_vehicle = rng.random::<f64>() < t.objcont1_is_vehicle;
                        let obj = if is_vehicle {
                            other_vehicle(&mut rng)
                        } else {
                            p_multi_o.draw(&mut rng).to_string()
                        };
                        let mut frontal = rng.random::<f64>() < t.two_other_frontal;
                        // Keep two-vehicle "other" cases from forming a head-on by chance.
                        if n_veh == 2
                            && v == 2
                            && frontal
                            && frontal_prev
                            && contact_prev
                            && is_vehicle
                        {
                            frontal = false;
                        }
                        if v == 1 {
                            frontal_prev = frontal;
                            contact_prev = is_vehicle;
                        }
                        if frontal {
                            ("F".to_string(), p_dof_f.draw(&mut rng).to_string(), obj)
                        } else {
                            let (g, d) = non_frontal(&mut rng);
                            (g, d, obj)
                        }
                    }
                };
                let extent = p_extent
                    .get(dv_band(dvtotal))
                    .or_else(|| p_extent.get("unknown"))
                    .map_or("NA", |p| p.draw(&mut rng))
                    .to_string();
                nv += 1;
                let _ = writeln!(
                    ve,
                    "\"{nv}\",{},{caseno},{dof},{extent},{},{obj},{psu},{w:.3},{v}",
                    quoted(&caseid),
                    quoted(&gad),
                );
            }

            let band = dv_band(dvtotal);
            let n_occ = count(p_occ.draw(&mut rng));
            for o in 1..=n_occ {
                let seat = if o == 1 {
                    occ.first.draw(&mut rng)
                } else {
                    occ.other.draw(&mut rng)
                };
                let age = match occ.age.draw(&mut rng) {
                    "NA" => "NA".to_string(),
                    bin => {
                        let (lo, hi) = bin
                            .split_once('-')
                            .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
                            .unwrap_or(AGE_BINS[2]);
                        rng.random_range(lo..=hi).to_string()
                    }
                };
                let sex = occ.sex.draw(&mut rng).to_string();
                let height = if rng.random::<f64>() < occ.height_missing {
                    "NA".to_string()
                } else {
                    let (m, sd) = if sex == "1" || sex == "NA" {
                        (t.height_male_mean, t.height_male_sd)
                    } else {
                        (t.height_female_mean, t.height_female_sd)
                    };
                    let lo = f64::from(*cb::HEIGHT_RANGE_CM.start());
                    let hi = f64::from(*cb::HEIGHT_RANGE_CM.end());
                    format!("{}", normal(&mut rng, m, sd).round().clamp(lo, hi))
                };
                let mais = occ
                    .mais
                    .get(band)
                    .or_else(|| occ.mais.get("unknown"))
                    .map_or("NA", |p| p.draw(&mut rng))
                    .to_string();
                // The measured shares collapse the time-to-death codes 1–95 to `fatal`; the
                // sample writes them as code 1.
                let death = match occ.death.get(&mais).map_or("NA", |p| p.draw(&mut rng)) {
                    "fatal" => "1".to_string(),
                    d => d.to_string(),
                };
                no += 1;
                let _ = writeln!(
                    oa,
                    "\"{no}\",{age},{},{},{caseno},{death},{height},{mais},{},{o},{psu},{w:.3},{seat},{sex},{v}",
                    occ.bag.draw(&mut rng),
                    quoted(&caseid),
                    occ.manuse.draw(&mut rng),
                );
            }
        }
    }
    [gv, ve, oa]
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
        let [gv, ve, oa] = generate_year(&t, year, s);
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
