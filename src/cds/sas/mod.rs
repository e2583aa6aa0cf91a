//! NASS CDS as NHTSA distributes it: SAS7BDAT data sets and SAS transport (XPT) files, read
//! into the same raw frames as the CSV reader, with SAS missing codes (`.`, `.U`, `.N`, `.A`, …)
//! kept beside each numeric column instead of collapsing to null.
//!
//! - [`read`]: one SAS7BDAT / XPT file → raw frame (`polars-readstat-rs`), the ingest's
//!   [`SasReader`],
//! - [`missing`]: SAS missing codes and their meaning per NASS variable,
//! - [`fixture`]: SAS files built from CSV exports for tests and benchmarks (`readstat`).

pub mod fixture;
pub mod missing;
pub(crate) mod read;

pub use missing::{missing_column, MissingCategory, MissingTable, SasMissing, MISSING_SUFFIX};
pub use read::{read_sas, SasError, SasFormat, SasReader};
