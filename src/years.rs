//! Accident-year selections: `2005-2011`, `2004,2006-2008`, or a TOML list of years.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;

/// A sorted, de-duplicated, non-empty set of accident years.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Years(Vec<u16>);

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{text}` is not a year selection ({why}); write e.g. `2005-2011` or `2004,2006-2008`")]
pub struct YearsError {
    pub(crate) text: String,
    pub(crate) why: String,
}

impl Years {
    pub fn new(mut years: Vec<u16>) -> Result<Self, YearsError> {
        years.sort_unstable();
        years.dedup();
        if years.is_empty() {
            return Err(YearsError {
                text: String::new(),
                why: "no years".into(),
            });
        }
        Ok(Years(years))
    }
    pub fn as_slice(&self) -> &[u16] {
        &self.0
    }
    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }
    pub(crate) fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl FromStr for Years {
    type Err = YearsError;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let err = |why: &str| YearsError {
            text: text.to_string(),
            why: why.to_string(),
        };
        let year = |s: &str| -> Result<u16, YearsError> {
            let y: u16 = s
                .trim()
                .parse()
                .map_err(|_| err(&format!("`{}` is not a year", s.trim())))?;
            if !(1970..=2100).contains(&y) {
                return Err(err(&format!("{y} is outside 1970-2100")));
            }
            Ok(y)
        };
        let mut out = Vec::new();
        for part in text.split(',').filter(|p| !p.trim().is_empty()) {
            match part.split_once('-') {
                Some((a, b)) => {
                    let (a, b) = (year(a)?, year(b)?);
                    if a > b {
                        return Err(err(&format!("range {a}-{b} runs backwards")));
                    }
                    out.extend(a..=b);
                }
                None => out.push(year(part)?),
            }
        }
        Years::new(out).map_err(|_| err("no years"))
    }
}

impl fmt::Display for Years {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Compact ranges: 2004,2006-2008
        let mut parts = Vec::new();
        let mut i = 0;
        while i < self.0.len() {
            let mut j = i;
            while j + 1 < self.0.len() && self.0[j + 1] == self.0[j] + 1 {
                j += 1;
            }
            parts.push(if i == j {
                self.0[i].to_string()
            } else {
                format!("{}-{}", self.0[i], self.0[j])
            });
            i = j + 1;
        }
        f.write_str(&parts.join(","))
    }
}

impl Serialize for Years {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for Years {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(YearsVisitor)
    }
}

const EXPECTED: &str =
    "a year selection: text such as \"2005-2011\" or \"2004,2006-2008\", a year, or a list of years";

/// `years` as text, one integer year or a list of integer years; anything else (a fraction, a
/// table) is an error that says what a year selection is.
struct YearsVisitor;

fn one_year<E: serde::de::Error>(v: i64) -> Result<u16, E> {
    u16::try_from(v)
        .ok()
        .filter(|y| (1970..=2100).contains(y))
        .ok_or_else(|| E::custom(format!("{v} is not an accident year (1970-2100)")))
}

impl<'de> serde::de::Visitor<'de> for YearsVisitor {
    type Value = Years;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(EXPECTED)
    }

    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Years, E> {
        v.parse().map_err(E::custom)
    }

    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Years, E> {
        Years::new(vec![one_year(v)?]).map_err(E::custom)
    }

    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Years, E> {
        self.visit_i64(i64::try_from(v).unwrap_or(i64::MAX))
    }

    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Years, E> {
        Err(E::custom(format!(
            "`{v}` is not a year (years are whole numbers); expected {EXPECTED}"
        )))
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Years, A::Error> {
        use serde::de::Error;
        let mut out = Vec::new();
        while let Some(v) = seq.next_element::<toml::Value>()? {
            match v {
                toml::Value::Integer(y) => out.push(one_year(y)?),
                other => {
                    return Err(A::Error::custom(format!(
                        "`{other}` in the list of years is not a year (years are whole numbers)"
                    )))
                }
            }
        }
        Years::new(out).map_err(|_| A::Error::custom("the list of years is empty"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_values_that_are_not_year_selections_say_so() {
        #[derive(Debug, serde::Deserialize)]
        struct P {
            #[allow(dead_code)]
            years: Years,
        }
        let err = |t: &str| toml::from_str::<P>(t).unwrap_err().to_string();
        let e = err("years = 2005.5");
        assert!(
            e.contains("`2005.5` is not a year") && !e.contains("untagged"),
            "{e}"
        );
        assert!(err("years = [2005, 2006.5]").contains("`2006.5`"));
        assert!(err("years = []").contains("empty"));
        assert!(err("years = 1850").contains("1850 is not an accident year"));
        assert!(
            err("years = true").contains("a year selection"),
            "{}",
            err("years = true")
        );
        let ok: P = toml::from_str("years = 2007").unwrap();
        assert_eq!(ok.years.as_slice(), &[2007]);
        let ok: P = toml::from_str("years = [2008, 2005]").unwrap();
        assert_eq!(ok.years.as_slice(), &[2005, 2008]);
    }

    #[test]
    fn parses_ranges_and_lists() {
        let y: Years = "2004, 2006-2008".parse().unwrap();
        assert_eq!(y.as_slice(), &[2004, 2006, 2007, 2008]);
        assert_eq!(y.to_string(), "2004,2006-2008");
        assert!("2011-2005".parse::<Years>().is_err());
        assert!("20x5"
            .parse::<Years>()
            .unwrap_err()
            .to_string()
            .contains("20x5"));
    }
}
