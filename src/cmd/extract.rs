//! `fsm extract --pulse test1.csv@56 --pulse test2.csv@24 --model start.toml --out fitted.toml`:
//! fit a model's spring force levels (and with `--fit-mass` its mass split) to measured barrier
//! pulses; prints the fitted factors and the residual per pulse as JSON.

use std::path::PathBuf;

use crate::vehicle::extract::{extract, ExtractOptions, MeasuredPulse};
use crate::vehicle::VehicleModel;

#[derive(Debug, clap::Args)]
pub(crate) struct ExtractArgs {
    /// A measured barrier pulse as FILE@KPH: a CSV with columns `t_s` and `accel_g`
    /// (compartment deceleration positive, t = 0 at first contact) and its test speed.
    /// Give several for a multi-event extraction.
    #[arg(long = "pulse", value_name = "FILE@KPH", required = true, value_parser = parse_pulse)]
    pub(crate) pulses: Vec<PulseArg>,
    /// The start model (TOML).
    #[arg(long)]
    pub(crate) model: PathBuf,
    /// Where to write the fitted model.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Also fit the mass split (total mass kept).
    #[arg(long)]
    pub(crate) fit_mass: bool,
    /// Optimiser iterations (Nelder–Mead).
    #[arg(long, default_value_t = ExtractOptions::default().max_iters)]
    pub(crate) iters: u64,
}

/// A `--pulse FILE@KPH`: the pulse file and its test speed (km/h).
#[derive(Debug, Clone)]
pub(crate) struct PulseArg {
    file: PathBuf,
    speed_kph: f64,
}

/// `FILE@KPH`; a malformed one is a usage error (exit 2), as any argument the parser rejects.
fn parse_pulse(arg: &str) -> Result<PulseArg, String> {
    let (file, speed) = arg
        .rsplit_once('@')
        .ok_or_else(|| "expected FILE@KPH, e.g. test1.csv@56".to_string())?;
    let speed_kph = speed
        .parse()
        .map_err(|e| format!("`{speed}` is not a speed in km/h: {e}"))?;
    Ok(PulseArg {
        file: PathBuf::from(file),
        speed_kph,
    })
}

pub fn run(args: ExtractArgs) -> anyhow::Result<()> {
    let start = VehicleModel::load(&args.model)?;
    let pulses = args
        .pulses
        .iter()
        .map(|a| MeasuredPulse::from_csv(&a.file, a.speed_kph))
        .collect::<Result<Vec<_>, _>>()?;
    let opts = ExtractOptions {
        fit_mass: args.fit_mass,
        max_iters: args.iters,
        ..ExtractOptions::default()
    };
    let fit = extract(&start, &pulses, &opts)?;
    crate::table::write_text(&args.out, &fit.model.to_toml()?)?;
    let json = serde_json::json!({
        "model": args.out.display().to_string(),
        "cost": fit.cost,
        "iterations": fit.iterations,
        "spring_factors": fit
            .spring_factors
            .iter()
            .map(|(n, f)| (n.clone(), serde_json::json!(f)))
            .collect::<serde_json::Map<_, _>>(),
        "masses_kg": fit.model.spec.masses.iter().map(|m| (m.name.clone(), serde_json::json!(m.kg))).collect::<serde_json::Map<_, _>>(),
        "residuals": fit.residuals,
    });
    outln!("{}", serde_json::to_string_pretty(&json)?)?;
    Ok(())
}
