//! `kestrel design`: coefficients of a design.

use clap::{Args, ValueEnum};
use kestrel_signal::design::{BandType, IirFamily, Window, firwin, iir_design, moving_average};
use serde_json::json;

use crate::{CliError, parse_list};

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Family {
    Butter,
    Cheby1,
    Bessel,
    Fir,
    Ma,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Band {
    Lowpass,
    Highpass,
    Bandpass,
    Bandstop,
}

impl From<Band> for BandType {
    fn from(b: Band) -> Self {
        match b {
            Band::Lowpass => BandType::Lowpass,
            Band::Highpass => BandType::Highpass,
            Band::Bandpass => BandType::Bandpass,
            Band::Bandstop => BandType::Bandstop,
        }
    }
}

/// Arguments of `kestrel design`.
#[derive(Debug, Args)]
pub struct DesignArgs {
    /// Filter family.
    #[arg(value_enum)]
    family: Family,
    /// Order (IIR families).
    #[arg(long, default_value_t = 4)]
    order: usize,
    /// Cutoff in Hz; two comma-separated edges for band-pass/band-stop.
    #[arg(long, default_value = "10")]
    cutoff: String,
    /// Sample rate in Hz.
    #[arg(long, default_value_t = 100.0)]
    fs: f64,
    /// Band type.
    #[arg(long, value_enum, default_value_t = Band::Lowpass)]
    band: Band,
    /// Pass-band ripple in dB (cheby1).
    #[arg(long, default_value_t = 1.0)]
    ripple: f64,
    /// Number of taps (fir).
    #[arg(long, default_value_t = 31)]
    taps: usize,
    /// Window (fir): rect, hann, hamming, blackman, kaiserBETA.
    #[arg(long, default_value = "hamming")]
    window: String,
    /// Window length in samples (ma).
    #[arg(long, default_value_t = 5)]
    len: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &DesignArgs) -> Result<(), CliError> {
    let band: BandType = a.band.into();
    let family_name = match a.family {
        Family::Butter => "butter",
        Family::Cheby1 => "cheby1",
        Family::Bessel => "bessel",
        Family::Fir => "fir",
        Family::Ma => "ma",
    };
    match a.family {
        Family::Butter | Family::Cheby1 | Family::Bessel => {
            let cutoff = parse_list(&a.cutoff, "--cutoff")?;
            let family = match a.family {
                Family::Butter => IirFamily::Butterworth,
                Family::Cheby1 => IirFamily::Chebyshev1 {
                    ripple_db: a.ripple,
                },
                _ => IirFamily::Bessel,
            };
            let d = iir_design(family, a.order, &cutoff, band, a.fs)?;
            if a.json {
                let obj = json!({"family": family_name, "fs": a.fs, "order": a.order,
                    "band": band.name(), "cutoff_hz": cutoff, "sos": d.sos()});
                println!("{obj}");
            } else {
                println!("{}", d.describe());
                println!(
                    "{:>3} {:>22} {:>22} {:>22} {:>4} {:>22} {:>22}",
                    "sec", "b0", "b1", "b2", "a0", "a1", "a2"
                );
                for (i, r) in d.sos().iter().enumerate() {
                    println!(
                        "{i:>3} {:>22.15e} {:>22.15e} {:>22.15e} {:>4} {:>22.15e} {:>22.15e}",
                        r[0], r[1], r[2], r[3], r[4], r[5]
                    );
                }
            }
        }
        Family::Fir | Family::Ma => {
            let d = if matches!(a.family, Family::Fir) {
                let cutoff = parse_list(&a.cutoff, "--cutoff")?;
                firwin(a.taps, &cutoff, band, Window::parse(&a.window)?, a.fs)?
            } else {
                moving_average(a.len, a.fs)?
            };
            if a.json {
                let obj = json!({"family": family_name, "fs": a.fs, "band": d.band().name(),
                    "cutoff_hz": d.cutoff_hz(), "window": d.window().name(), "taps": d.taps()});
                println!("{obj}");
            } else {
                println!(
                    "{family_name} {} taps, window {}, fs {} Hz, group delay {} samples",
                    d.taps().len(),
                    d.window().name(),
                    a.fs,
                    (d.taps().len() as f64 - 1.0) / 2.0
                );
                for (i, t) in d.taps().iter().enumerate() {
                    println!("h[{i:>3}] = {t:>22.15e}");
                }
            }
        }
    }
    Ok(())
}
