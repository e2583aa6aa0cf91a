//! Injury risk curves P(AIS ≥ n | HIC or CTI), n = 1..6, from named curve sets in
//! `pipelines/tables/risk_curves.toml` (embedded; a pipeline may point at another file), and the
//! AIS probability vector P(AIS = n) = P(≥n) − P(≥n+1), n = 0..6.
//!
//! Published curves cross at high metric values (the Prasad/Mertz AIS 4/5/6 curves above HIC
//! ≈ 3250); the exceedance curve is therefore clamped from AIS1 upwards,
//! P(≥n+1) ← min(P(≥n+1), P(≥n)), which keeps every AIS probability non-negative and the
//! vector summing to one.

use serde::{Deserialize, Serialize};

use super::InjuryError;

/// Which injury metric a curve set takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    Hic,
    Cti,
    /// Peak axial femur load of one leg, kN (knee–thigh–hip curves), scaled to the mid-size
    /// male's tolerance.
    Femur,
    /// Sternal deflection, mm, scaled to the mid-size male's chest (the dummy's CTI deflection
    /// intercept against the 50th male's).
    ChestDeflection,
}

/// A curve's functional form and parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "form", rename_all = "snake_case")]
pub(crate) enum Form {
    /// P = 1 / (1 + exp(a + c/x − b·x)).
    Logistic { a: f64, b: f64, c: f64 },
    /// P = Φ((ln x − μ) / σ).
    Lognormal { mu: f64, sigma: f64 },
    /// P = 1 − exp(−(x/λ)^k).
    Weibull { lambda: f64, k: f64 },
    /// P(x) = P_base(x − dx): an explicit extrapolation from another curve of the set.
    Shifted { base: u8, dx: f64 },
    /// P = 1 / (1 + exp(a − age_per_year·age − b·x^c)): a power-law logistic with an age
    /// term, the occupant's age in years (the set's `reference_age` when it has none).
    PowerLogistic {
        a: f64,
        b: f64,
        c: f64,
        #[serde(default)]
        age_per_year: f64,
    },
    /// P = 0: a level the region does not reach (e.g. AIS 4+ of the knee–thigh–hip complex).
    Zero,
}

/// One curve P(AIS ≥ n).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Curve {
    pub(crate) n: u8,
    #[serde(flatten)]
    pub(crate) form: Form,
    /// Provenance tag: primary | secondary | fitted | assumed.
    pub(crate) tag: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurveSet {
    pub name: String,
    pub metric: Metric,
    pub(crate) description: String,
    pub(crate) source: String,
    /// The age a curve with an age term is read at when the occupant's age is not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) reference_age: Option<f64>,
    pub(crate) curve: Vec<Curve>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RiskCurveFile {
    pub set: Vec<CurveSet>,
}

const EMBEDDED: &str = include_str!("../../pipelines/tables/risk_curves.toml");
pub(crate) const EMBEDDED_PATH: &str = "pipelines/tables/risk_curves.toml";

/// Number of AIS levels in a probability vector (0..6).
pub const AIS_LEVELS: usize = 7;

impl super::DataTable for RiskCurveFile {
    const EMBEDDED: &'static str = EMBEDDED;
    const EMBEDDED_PATH: &'static str = EMBEDDED_PATH;

    fn parse(text: &str, path: &str) -> Result<Self, InjuryError> {
        let f: RiskCurveFile = toml::from_str(text).map_err(|e| InjuryError::table(path, e))?;
        for s in &f.set {
            s.validate().map_err(|source| InjuryError::CurveSet {
                path: path.to_string(),
                set: s.name.clone(),
                source,
            })?;
        }
        Ok(f)
    }
}

impl RiskCurveFile {
    /// The set called `name`, which must take `metric`.
    pub(crate) fn get(&self, name: &str, metric: Metric) -> Result<&CurveSet, InjuryError> {
        let s = self.set.iter().find(|s| s.name == name).ok_or_else(|| {
            InjuryError::UnknownCurveSet {
                name: name.to_string(),
                known: self
                    .set
                    .iter()
                    .filter(|s| s.metric == metric)
                    .map(|s| s.name.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
            }
        })?;
        if s.metric != metric {
            return Err(InjuryError::WrongMetric {
                name: name.to_string(),
                expected: metric,
            });
        }
        Ok(s)
    }
}

/// Why a risk-curve set cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InvalidCurveSet(pub String);

impl CurveSet {
    fn validate(&self) -> Result<(), InvalidCurveSet> {
        for n in 1..=6u8 {
            let c = self.curve.iter().filter(|c| c.n == n).count();
            if c != 1 {
                return Err(InvalidCurveSet(format!(
                    "needs exactly one curve for AIS {n}+, found {c}"
                )));
            }
        }
        for c in &self.curve {
            let ok = match c.form {
                Form::Logistic { a, b, c } => a.is_finite() && b.is_finite() && c.is_finite(),
                Form::Lognormal { mu, sigma } => mu.is_finite() && sigma > 0.0,
                Form::Weibull { lambda, k } => lambda > 0.0 && k > 0.0,
                Form::Zero => true,
                Form::PowerLogistic {
                    a,
                    b,
                    c,
                    age_per_year,
                } => {
                    a.is_finite()
                        && b.is_finite()
                        && c > 0.0
                        && age_per_year.is_finite()
                        && (age_per_year == 0.0 || self.reference_age.is_some_and(f64::is_finite))
                }
                Form::Shifted { base, dx } => {
                    dx.is_finite()
                        && self
                            .curve
                            .iter()
                            .any(|b| b.n == base && !matches!(b.form, Form::Shifted { .. }))
                }
            };
            if !ok {
                return Err(InvalidCurveSet(format!(
                    "AIS {}+ curve has invalid parameters (a shifted curve needs a non-shifted base, \
                     a curve with an age term a set reference_age)",
                    c.n
                )));
            }
        }
        Ok(())
    }

    fn curve(&self, n: u8) -> &Curve {
        self.curve
            .iter()
            .find(|c| c.n == n)
            .expect("validate guarantees n = 1..6")
    }

    /// The published (unclamped) P(AIS ≥ n) at metric value `x` ≥ 0, at the set's reference
    /// age.
    pub fn raw(&self, n: u8, x: f64) -> f64 {
        self.raw_at(n, x, None)
    }

    /// [`raw`](Self::raw) for an occupant of `age` years (`None`: the set's reference age).
    pub(crate) fn raw_at(&self, n: u8, x: f64, age: Option<f64>) -> f64 {
        let age = age.or(self.reference_age).unwrap_or(0.0);
        match self.curve(n).form {
            Form::Shifted { base, dx } => eval(&self.curve(base).form, (x - dx).max(0.0), age),
            ref f => eval(f, x, age),
        }
    }

    /// Whether any curve of the set reads the occupant's age.
    #[cfg(test)]
    fn has_age_term(&self) -> bool {
        self.curve.iter().any(
            |c| matches!(c.form, Form::PowerLogistic { age_per_year, .. } if age_per_year != 0.0),
        )
    }

    /// Clamped exceedance curve: `[P(≥0) = 1, P(≥1), …, P(≥6), P(≥7) = 0]`, non-increasing.
    pub(crate) fn exceedance(&self, x: f64) -> Result<[f64; AIS_LEVELS + 1], InjuryError> {
        self.exceedance_at(x, None)
    }

    /// [`exceedance`](Self::exceedance) for an occupant of `age` years.
    pub(crate) fn exceedance_at(
        &self,
        x: f64,
        age: Option<f64>,
    ) -> Result<[f64; AIS_LEVELS + 1], InjuryError> {
        if !(x.is_finite() && x >= 0.0) {
            return Err(InjuryError::BadMetric {
                set: self.name.clone(),
                value: x,
            });
        }
        let mut p = [0.0; AIS_LEVELS + 1];
        p[0] = 1.0;
        for n in 1..=6u8 {
            let i = n as usize;
            p[i] = self.raw_at(n, x, age).clamp(0.0, 1.0).min(p[i - 1]);
        }
        Ok(p)
    }

    /// P(AIS = n), n = 0..6: non-negative and summing to one.
    pub(crate) fn ais_vector(&self, x: f64) -> Result<[f64; AIS_LEVELS], InjuryError> {
        self.ais_vector_at(x, None)
    }

    /// [`ais_vector`](Self::ais_vector) for an occupant of `age` years.
    pub fn ais_vector_at(
        &self,
        x: f64,
        age: Option<f64>,
    ) -> Result<[f64; AIS_LEVELS], InjuryError> {
        let p = self.exceedance_at(x, age)?;
        let mut v = [0.0; AIS_LEVELS];
        for n in 0..AIS_LEVELS {
            v[n] = p[n] - p[n + 1];
        }
        Ok(v)
    }
}

fn logistic(z: f64) -> f64 {
    // 1 / (1 + e^z) without overflow for large |z|.
    if z > 0.0 {
        let e = (-z).exp();
        e / (1.0 + e)
    } else {
        1.0 / (1.0 + z.exp())
    }
}

fn eval(form: &Form, x: f64, age: f64) -> f64 {
    match *form {
        Form::PowerLogistic {
            a,
            b,
            c,
            age_per_year,
        } => logistic(a - age_per_year * age - b * x.powf(c)),
        Form::Logistic { a, b, c } => {
            if x == 0.0 && c > 0.0 {
                return 0.0; // c/x → +∞
            }
            let cx = if c == 0.0 { 0.0 } else { c / x };
            logistic(a + cx - b * x)
        }
        Form::Lognormal { mu, sigma } => {
            if x == 0.0 {
                return 0.0;
            }
            let z = (x.ln() - mu) / sigma;
            0.5 * statrs::function::erf::erfc(-z / std::f64::consts::SQRT_2)
        }
        Form::Weibull { lambda, k } => 1.0 - (-(x / lambda).powf(k)).exp(),
        Form::Zero => 0.0,
        Form::Shifted { .. } => unreachable!("shifted curves are resolved by CurveSet::raw"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::injury::DataTable;

    #[test]
    fn the_age_dependent_deflection_curve_is_laituris_and_ncaps() {
        let f = RiskCurveFile::embedded();
        let l = f.get("laituri_2005_age", Metric::ChestDeflection).unwrap();
        assert!(l.has_age_term());
        let ncap = |d: f64| 1.0 / (1.0 + (10.5456 - 1.568 * d.powf(0.4612)).exp());
        // at the reference age 35 it is NHTSA's 2008 NCAP curve
        for d in [10.0, 25.0, 40.0, 63.0, 90.0] {
            assert!((l.raw(3, d) - ncap(d)).abs() < 1e-4, "{d}: {}", l.raw(3, d));
        }
        // 63 mm, the Hybrid III 50th male's limit: about even odds at 35
        assert!((l.raw(3, 63.0) - 0.5).abs() < 0.03);
        // older chests are weaker: the logit moves by 0.05861 a year
        let logit = |p: f64| (p / (1.0 - p)).ln();
        let (p30, p70) = (l.raw_at(3, 40.0, Some(30.0)), l.raw_at(3, 40.0, Some(70.0)));
        assert!(p70 > p30);
        assert!((logit(p70) - logit(p30) - 40.0 * 0.05861).abs() < 1e-9);
        // every level is the AIS 3+ curve at a deflection scaled by 1.437 per level
        let s = 1.154_f64 / 0.803;
        for n in 1..=6u8 {
            let k = s.powi(3 - n as i32);
            assert!(
                (l.raw(n, 30.0) - l.raw(3, 30.0 * k)).abs() < 2e-4,
                "AIS {n}+"
            );
        }
        let v = l.ais_vector_at(50.0, Some(45.0)).unwrap();
        assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-12 && v.iter().all(|&x| x >= 0.0));
    }

    #[test]
    fn a_curve_with_an_age_term_needs_a_reference_age() {
        let text = "[[set]]\nname=\"x\"\nmetric=\"chest_deflection\"\ndescription=\"\"\nsource=\"\"\ncurve=[\n{n=1, form=\"power_logistic\", a=1.0, b=1.0, c=0.5, age_per_year=0.1, tag=\"x\"},\n{n=2, form=\"zero\", tag=\"x\"},{n=3, form=\"zero\", tag=\"x\"},{n=4, form=\"zero\", tag=\"x\"},{n=5, form=\"zero\", tag=\"x\"},{n=6, form=\"zero\", tag=\"x\"}]\n";
        let e = <RiskCurveFile as crate::injury::DataTable>::parse(text, "t.toml").unwrap_err();
        assert!(e.to_string().contains("reference_age"), "{e}");
        let ok = text.replace("source=\"\"\n", "source=\"\"\nreference_age=35.0\n");
        assert!(<RiskCurveFile as crate::injury::DataTable>::parse(&ok, "t.toml").is_ok());
    }

    #[test]
    fn prasad_mertz_matches_the_reference_values() {
        let f = RiskCurveFile::embedded();
        let pm = f.get("prasad_mertz", Metric::Hic).unwrap();
        // injury-risk.md: at HIC 1000, AIS3+ 0.533, AIS4+ 0.169.
        assert!(
            (pm.raw(3, 1000.0) - 0.533).abs() < 0.001,
            "{}",
            pm.raw(3, 1000.0)
        );
        assert!(
            (pm.raw(4, 1000.0) - 0.169).abs() < 0.001,
            "{}",
            pm.raw(4, 1000.0)
        );
        // the two HIC families disagree at HIC 1000 (AIS3+ 0.23 vs 0.53)
        let ln = f.get("lognormal_nhtsa", Metric::Hic).unwrap();
        assert!(
            (ln.raw(3, 1000.0) - 0.23).abs() < 0.01,
            "{}",
            ln.raw(3, 1000.0)
        );
        // the AIS 4/5/6 curves cross above HIC ≈ 3250: raw crosses, clamped does not
        assert!(pm.raw(6, 4000.0) > pm.raw(5, 4000.0));
        let e = pm.exceedance(4000.0).unwrap();
        assert!(e.windows(2).all(|w| w[1] <= w[0]));
    }

    #[test]
    fn weibull_stand_ins_track_the_logistic_cti_curves() {
        // injury-risk.md: Weibull fits within 0.037 of the logistic set (the fit range is CTI
        // 0..2.5, where 0.0371 rounds to the quoted 0.037; beyond it the AIS5+ pair drifts to 0.039).
        let f = RiskCurveFile::embedded();
        let lg = f.get("kleinberger_logistic", Metric::Cti).unwrap();
        let wb = f.get("weibull_fit", Metric::Cti).unwrap();
        for n in 2..=5u8 {
            let worst = (0..=250)
                .map(|k| k as f64 * 0.01)
                .map(|x| (lg.raw(n, x) - wb.raw(n, x)).abs())
                .fold(0.0, f64::max);
            assert!(worst < 0.0375, "AIS{n}+: {worst}");
        }
        // the assumed extrapolations bracket the published curves
        for x in [0.3, 0.8, 1.5, 2.5] {
            assert!(lg.raw(1, x) >= lg.raw(2, x) && lg.raw(6, x) <= lg.raw(5, x));
        }
    }

    #[test]
    fn kuppa_femur_curves_match_their_closed_forms() {
        let f = RiskCurveFile::embedded();
        let k = f.get("kuppa_2001", Metric::Femur).unwrap();
        // P(KTH AIS 2+) = 1 / (1 + exp(5.7949 − 0.5196 F)): 50 % at F = 11.15 kN.
        let f50 = 5.7949 / 0.5196;
        assert!((k.raw(2, f50) - 0.5).abs() < 1e-12);
        assert!((k.raw(2, 6.0) - 1.0 / (1.0 + (5.7949f64 - 0.5196 * 6.0).exp())).abs() < 1e-12);
        assert!((k.raw(3, 10.0) - 1.0 / (1.0 + (4.9795f64 - 0.326 * 10.0).exp())).abs() < 1e-12);
        // no AIS 4+ from the femur; the clamped AIS 3+ never exceeds AIS 2+
        let e = k.exceedance(1.0).unwrap();
        assert_eq!(e[4], 0.0);
        assert!(e[3] <= e[2]);
        let v = k.ais_vector(15.0).unwrap();
        assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn vectors_sum_to_one_at_zero_and_errors_name_the_set() {
        let f = RiskCurveFile::embedded();
        let pm = f.get("prasad_mertz", Metric::Hic).unwrap();
        let v = pm.ais_vector(0.0).unwrap();
        assert_eq!(v[0], 1.0);
        assert!(pm.ais_vector(-1.0).is_err());
        assert!(pm.ais_vector(f64::NAN).is_err());
        assert!(matches!(
            f.get("prasad_mertz", Metric::Cti),
            Err(InjuryError::WrongMetric { .. })
        ));
        let e = f.get("nope", Metric::Hic).unwrap_err().to_string();
        assert!(e.contains("prasad_mertz"), "{e}");
        let missing = "[[set]]\nname=\"x\"\nmetric=\"hic\"\ndescription=\"\"\nsource=\"\"\ncurve=[{n=1, form=\"weibull\", lambda=1.0, k=1.0, tag=\"x\"}]\n";
        let e = RiskCurveFile::parse(missing, "r.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("r.toml") && e.contains("AIS 2+"), "{e}");
    }
}
