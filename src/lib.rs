//! # kvs
//!
//! Umbrella crate of the kvs project: kinematic visual servoing for vision-guided robot
//! manipulators. It re-exports the workspace crates and hosts the runnable examples, cross-crate
//! tests and benchmarks. Library users depend on the crates directly (`cargo add kvs-core`).

#![forbid(unsafe_code)]

/// Robot models, kinematics and rigid-body dynamics (`kvs-core`).
pub use kvs_core as core;

/// Simulator: plant, targets, camera, scenarios, metrics, recording (`kvs-sim`).
pub use kvs_sim as sim;

/// The examples' command line (clap): `--out DIR` always, and the flags each example asks for;
/// `--help` prints them, an unknown flag or a flag without its value is an error (exit 2), and
/// a config file that cannot be read or parsed is an error that names the file.
pub mod cli {
    use clap::{Arg, ArgAction, ArgMatches, Command};

    /// What an example accepts, built up flag by flag.
    pub struct Example {
        cmd: Command,
    }

    /// The parsed command line.
    pub struct Args {
        /// Output folder (`--out`, default `out`).
        pub out: String,
        /// `--seed N`, when the example takes it.
        pub seed: Option<u64>,
        /// `--duration S` (s), when the example takes it.
        pub duration: Option<f64>,
        /// The configuration of `--config FILE.toml`, read and validated.
        pub config: Option<kvs_core::ControllerConfig>,
        /// Everything, for the example's own flags.
        pub matches: ArgMatches,
    }

    impl Example {
        /// An example called `name` doing `about`.
        pub fn new(name: &'static str, about: &'static str) -> Self {
            Self {
                cmd: Command::new(name).about(about).arg(
                    Arg::new("out")
                        .long("out")
                        .value_name("DIR")
                        .default_value("out")
                        .help("Folder for plots, logs and reports (created)"),
                ),
            }
        }

        /// `--seed N`: the camera noise seed N and the plant's N + 100 (the suite's seeding).
        pub fn seed(self) -> Self {
            self.arg(
                Arg::new("seed")
                    .long("seed")
                    .value_name("N")
                    .value_parser(clap::value_parser!(u64))
                    .help("Noise seed: camera N, plant N + 100 (as `kvs-sim sweep` seeds)"),
            )
        }

        /// `--duration S`.
        pub fn duration(self) -> Self {
            self.arg(
                Arg::new("duration")
                    .long("duration")
                    .value_name("S")
                    .allow_negative_numbers(true)
                    .value_parser(positive)
                    .help("Simulated time (s)"),
            )
        }

        /// `--config FILE.toml`: a controller configuration instead of the preset.
        pub fn config(self) -> Self {
            self.arg(
                Arg::new("config")
                    .long("config")
                    .value_name("FILE.toml")
                    .help("Controller configuration (TOML, as configs/m16ib_fig6.toml)"),
            )
        }

        /// A boolean flag `--name`.
        pub fn flag(self, name: &'static str, help: &'static str) -> Self {
            self.arg(
                Arg::new(name)
                    .long(name)
                    .action(ArgAction::SetTrue)
                    .help(help),
            )
        }

        /// A flag `--name VALUE` restricted to `values`.
        pub fn choice(
            self,
            name: &'static str,
            values: &'static [&'static str],
            help: &'static str,
        ) -> Self {
            self.arg(
                Arg::new(name)
                    .long(name)
                    .value_parser(clap::builder::PossibleValuesParser::new(values))
                    .help(help),
            )
        }

        fn arg(mut self, a: Arg) -> Self {
            self.cmd = self.cmd.arg(a);
            self
        }

        /// Parses the process's arguments; exits with clap's message on bad ones, or with one
        /// naming the file when `--config` cannot be read.
        pub fn parse(self) -> Args {
            let matches = self.cmd.get_matches();
            let config = matches
                .get_one::<String>("config")
                .map(|p| match read_config(p) {
                    Ok(c) => c,
                    Err(e) => {
                        eprintln!("error: {e}");
                        std::process::exit(2);
                    }
                });
            Args {
                out: matches
                    .get_one::<String>("out")
                    .cloned()
                    .unwrap_or_else(|| "out".into()),
                seed: matches.try_get_one::<u64>("seed").ok().flatten().copied(),
                duration: matches
                    .try_get_one::<f64>("duration")
                    .ok()
                    .flatten()
                    .copied(),
                config,
                matches,
            }
        }
    }

    fn positive(s: &str) -> Result<f64, String> {
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
            _ => Err(format!("`{s}` is not a positive number of seconds")),
        }
    }

    /// A controller configuration from a TOML file; the error names the file.
    pub fn read_config(path: &str) -> Result<kvs_core::ControllerConfig, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read the config file {path}: {e}"))?;
        kvs_core::ControllerConfig::from_toml(&text).map_err(|e| format!("config file {path}: {e}"))
    }
}

/// The README's Rust snippets, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
