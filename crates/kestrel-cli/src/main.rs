//! The `kestrel` command line.
//!
//! Every failure prints one line `error: ...` on stderr and exits with status 2.
//! A command's output files are committed as one set (see `output.rs`); once
//! they are, the command exits 0 whatever happens after (warnings instead),
//! except that `kestrel run --strict` exits with status 3 when the run raised
//! warnings (its outputs are committed first, so they can be inspected).
//! SIGINT, SIGTERM or SIGHUP before that exits with status 130.

mod analyze_cmd;
mod compare_cmd;
mod demo_cmd;
mod design_cmd;
mod output;
mod plot;
mod recover_cmd;
mod report_cmd;
mod response_cmd;
mod run_cmd;
mod setup_cmd;
mod simulate_cmd;
mod spectrogram_plot;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Build and compare state estimators and sensor prefilters.
#[derive(Debug, Parser)]
#[command(name = "kestrel", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the embedded defaults: the paper's two tables as Monte Carlo studies and the bundled real drive.
    #[command(
        after_help = "Examples:\n  kestrel demo\n  kestrel demo --runs 50 --prefilter bessel:2:10 --out demo-bessel"
    )]
    Demo(demo_cmd::DemoArgs),
    /// Simulate a scenario into imu.csv, gnss.csv, truth.csv and scenario.json.
    #[command(
        after_help = "Examples:\n  kestrel simulate --scenario paper-vehicle --seed 3 --out sim\n  kestrel simulate --scenario my-flight.json --duration 60 --out sim"
    )]
    Simulate(simulate_cmd::SimulateArgs),
    /// Run the loosely coupled GNSS/INS integrator on a recording.
    #[command(allow_negative_numbers = true)]
    #[command(
        after_help = "Examples:\n  kestrel run --setup data/drive_0708/setup.toml --imu data/drive_0708/imu_1934.csv --gnss data/drive_0708/gnss_1934_sf.pos --out drive\n  kestrel run --imu sim/imu.csv --gnss sim/gnss.csv --truth sim/truth.csv --config sim/scenario.json --seed 3 --out run\n  kestrel run --format drive0708 --imu data/drive_0708/imu_1934.csv --gnss data/drive_0708/gnss_1934_sf.pos --gnss-interval 3 --gnss-noise 2 --prefilter butter:2:10 --out drive\n  kestrel run --format kfgins --imu imu.txt --gnss gnss.txt --out kf"
    )]
    Run(run_cmd::RunArgs),
    /// Sensor set-up files: print the template, or check a file and print it resolved.
    #[command(
        after_help = "Examples:\n  kestrel setup --template > my-setup.toml\n  kestrel setup --check data/drive_0708/setup.toml"
    )]
    Setup(setup_cmd::SetupArgs),
    /// Compare prefilter designs on a scenario (Monte Carlo) or a recording.
    #[command(
        after_help = "Examples:\n  kestrel compare --scenario paper-vehicle --prefilter butter:2:10 --prefilter bessel:4:10 --runs 20\n  kestrel compare --data drive0708 --prefilter butter:2:10 --prefilter ma:5 --out cmp"
    )]
    Compare(compare_cmd::CompareArgs),
    /// Spectra, vibration lines, Allan deviation and noise parameters of an IMU recording.
    #[command(
        after_help = "Examples:\n  kestrel analyze --format drive0708 --imu data/drive_0708/imu_1934.csv --to 30 --prefilter butter:2:10 --out static\n  kestrel analyze --imu sim/imu.csv --json --out noise"
    )]
    Analyze(analyze_cmd::AnalyzeArgs),
    /// Regenerate docs/results.md and its figures (the full studies; minutes).
    #[command(
        after_help = "Examples:\n  kestrel report --out docs\n  kestrel report --runs 20 --study-runs 5 --out /tmp/report"
    )]
    Report(report_cmd::ReportArgs),
    /// Design a filter and print its coefficients (scipy's sos / taps layout).
    #[command(allow_negative_numbers = true)]
    #[command(
        after_help = "Examples:\n  kestrel design butter --order 4 --cutoff 10 --fs 100\n  kestrel design cheby1 --order 3 --ripple 0.5 --cutoff 5,20 --band bandpass --json\n  kestrel design fir --taps 31 --cutoff 10 --window kaiser8.6 --json"
    )]
    Design(design_cmd::DesignArgs),
    /// Frequency response (magnitude, phase, group delay) of a prefilter spec.
    #[command(allow_negative_numbers = true)]
    #[command(
        after_help = "Examples:\n  kestrel response butter:4:10 --fs 100\n  kestrel response bessel:4:10 --fs 100 --freqs 1,5,10,31 --json\n  kestrel response fir:31:10 --fs 100 --plot bode.svg\n\nSpecs: none, ma:LEN, ema:CUTOFF_HZ, fir:TAPS:CUTOFF_HZ[:WINDOW], butter:ORDER:CUTOFF_HZ,\n       cheby1:ORDER:RIPPLE_DB:CUTOFF_HZ, bessel:ORDER:CUTOFF_HZ"
    )]
    Response(response_cmd::ResponseArgs),
    /// Finish or delete what a killed command left in or beside an output directory (any command writing there does it first).
    #[command(after_help = "Examples:\n  kestrel recover --out run")]
    Recover(recover_cmd::RecoverArgs),
}

/// A command failure: one line for the user.
#[derive(Debug)]
pub struct CliError(pub String);

impl<E: std::error::Error> From<E> for CliError {
    fn from(e: E) -> Self {
        CliError(e.to_string())
    }
}

/// The message of a panic payload.
fn panic_message(p: &(dyn std::any::Any + Send)) -> &str {
    p.downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| p.downcast_ref::<&str>().copied())
        .unwrap_or("")
}

/// Whether a panic payload is the standard library's "failed printing to
/// stdout: Broken pipe" (the reader of a pipe, e.g. `head`, went away).
fn is_broken_pipe(p: &(dyn std::any::Any + Send)) -> bool {
    panic_message(p).contains("Broken pipe")
}

fn main() -> ExitCode {
    // Output into a closed pipe ends the command quietly, as `cat` does,
    // instead of a panic and a backtrace.
    let default_hook = std::panic::take_hook();
    // After the outputs are committed a failure (e.g. printing into a closed
    // terminal) is a warning: the command has done its work.
    std::panic::set_hook(Box::new(move |info| {
        if output::committed() {
            eprintln!("warning: {}", panic_message(info.payload()));
        } else if !is_broken_pipe(info.payload()) {
            default_hook(info);
        }
    }));
    match std::panic::catch_unwind(run_cli) {
        Ok(code) => code,
        Err(p) if is_broken_pipe(&*p) || output::committed() => ExitCode::SUCCESS,
        Err(p) => std::panic::resume_unwind(p),
    }
}

fn run_cli() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                print!("{e}");
                return ExitCode::SUCCESS;
            }
            // clap's message folded onto one line, without the usage block.
            let text = e.render().to_string();
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.is_empty() && !l.starts_with("Usage:"))
                .collect();
            let line = line.join(" ");
            let line = line.strip_prefix("error: ").unwrap_or(&line);
            eprintln!("error: {line} (see --help)");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Demo(args) => demo_cmd::run(&args),
        Command::Simulate(args) => simulate_cmd::run(&args),
        Command::Run(args) => match run_cmd::run(&args) {
            Ok(0) => Ok(()),
            Ok(n) => {
                eprintln!(
                    "error: --strict: the run raised {n} warnings (listed above and in summary.json)"
                );
                return ExitCode::from(3);
            }
            Err(e) => Err(e),
        },
        Command::Setup(args) => setup_cmd::run(&args),
        Command::Compare(args) => compare_cmd::run(&args),
        Command::Report(args) => report_cmd::run(&args),
        Command::Analyze(args) => analyze_cmd::run(&args),
        Command::Design(args) => design_cmd::run(&args),
        Command::Response(args) => response_cmd::run(&args),
        Command::Recover(args) => recover_cmd::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError(msg)) if output::committed() => {
            eprintln!("warning: {}", msg.replace('\n', " "));
            ExitCode::SUCCESS
        }
        Err(CliError(msg)) => {
            eprintln!("error: {}", msg.replace('\n', " "));
            ExitCode::from(2)
        }
    }
}

/// Parse a comma-separated list of numbers.
pub fn parse_list(s: &str, what: &str) -> Result<Vec<f64>, CliError> {
    s.split(',')
        .map(|t| {
            let t = t.trim();
            t.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| CliError(format!("{what}: '{t}' is not a finite number")))
        })
        .collect()
}
