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
    pub text: String,
    pub why: String,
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
    pub fn len(&self) -> usize {
        self.0.len()
    }
    pub fn is_empty(&self) -> bool {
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
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Text(String),
            List(Vec<u16>),
        }
        match Raw::deserialize(d)? {
            Raw::Text(t) => t.parse().map_err(serde::de::Error::custom),
            Raw::List(l) => Years::new(l).map_err(serde::de::Error::custom),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
