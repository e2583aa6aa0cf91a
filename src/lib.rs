//! `fsm`: a fleet systems model. It estimates how many occupants are injured, and how badly,
//! across a crash environment (Harm = Σ p_i s_i), from NASS CDS field statistics (the weights
//! p_i), lumped-mass vehicle crash simulation, occupant approximating functions and injury risk
//! curves (the harm vectors s_i).
//!
//! One module per stage; stages exchange typed tables documented in docs/data-dictionary.md:
//! [`cds`] (ingest) → [`stats`] (case weights, field tables); [`vehicle`] (pulses) →
//! [`occupant`] (approximating functions) → [`injury`] (harm vectors); [`harm`] joins them;
//! [`report`] draws the validation report; [`pipeline`] runs the stages from a pipeline file.

pub mod cds;
pub mod chart;
pub mod cli;
pub mod cmd;
pub mod delimited;
pub mod dictionary;
pub mod domain;
pub mod dummy;
pub mod field_fit;
pub mod harm;
pub mod injury;
pub mod layout;
pub mod occupant;
pub mod optim;
pub mod pipeline;
pub mod report;
pub mod stats;
pub mod table;
pub mod uncertainty;
pub mod vehicle;
pub mod years;
