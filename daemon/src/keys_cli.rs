//! `serpd keys gen|show`: the operator link's MAVLink 2 signing key.
//!
//! The key is 32 bytes in a file of mode 0600 (`[operator] signing_key`). Ground stations
//! derive their key from a passphrase — SHA-256 of it, as MAVProxy (`signing key PASSPHRASE`)
//! and Mission Planner do — so `keys gen` makes the key from a passphrase too: the one given
//! with `--passphrase`, or a new random one (120 bits) printed once for the operator to
//! carry to the ground station. pymavlink takes the key's bytes: `keys show` prints them in
//! hex, with the fingerprint that `serpd status` and the log name the key by.

use crate::config::{self, Config};
use clap::Subcommand;
use serp_mavlink::{SecretKey, key_file};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Where `keys` puts the key when neither `--file` nor the config names one.
pub const DEFAULT_KEY: &str = "/etc/serpd/mavlink.key";
/// Characters of a generated passphrase (32: 5 bits each, no look-alikes 0/o, 1/l).
const ALPHABET: &[u8; 32] = b"abcdefghijkmnpqrstuvwxyz23456789";
/// Length of a generated passphrase: 24 × 5 = 120 bits.
const PASSPHRASE_LEN: usize = 24;

/// `serpd keys …`.
#[derive(Subcommand, Debug)]
pub enum KeysCommand {
    /// Write a new signing key (mode 0600) and print what ground stations need.
    Gen {
        /// Derive the key from this passphrase (as MAVProxy's `signing key` does); default: a
        /// new random passphrase, printed once.
        #[arg(long)]
        passphrase: Option<String>,
        /// The key file (default: the config's `[operator] signing_key`, else
        /// /etc/serpd/mavlink.key).
        #[arg(long)]
        file: Option<PathBuf>,
        /// Replace an existing key (every ground station then needs the new one).
        #[arg(long)]
        force: bool,
        /// Configuration file.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Print the key's fingerprint and its bytes in hex (pymavlink's `setup_signing`).
    Show {
        /// The key file (default as for `gen`).
        #[arg(long)]
        file: Option<PathBuf>,
        /// Configuration file.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
}

/// Runs a `keys` command; the error is for stderr (exit code 1).
pub fn run(command: KeysCommand) -> Result<(), String> {
    match command {
        KeysCommand::Gen {
            passphrase,
            file,
            force,
            config,
        } => {
            let path = key_path(file, &config);
            let (passphrase, made) = match passphrase {
                Some(p) if p.is_empty() || p.chars().any(char::is_whitespace) => {
                    return Err("--passphrase must be one word: MAVProxy's `signing key` \
                                takes its first word only"
                        .into());
                }
                Some(p) => (p, false),
                None => (
                    random_passphrase().map_err(|e| format!("random: {e}"))?,
                    true,
                ),
            };
            let key = SecretKey::from_passphrase(&passphrase);
            key_file::create(&path, &key, force).map_err(|e| e.to_string())?;
            println!(
                "signing key {} written to {}",
                key.fingerprint(),
                path.display()
            );
            if made {
                println!("passphrase (shown once; give it to each ground station): {passphrase}");
            }
            print_uses(&key, made.then_some(passphrase.as_str()));
            Ok(())
        }
        KeysCommand::Show { file, config } => {
            let path = key_path(file, &config);
            let key = key_file::load(&path).map_err(|e| e.to_string())?;
            println!("signing key {} in {}", key.fingerprint(), path.display());
            print_uses(&key, None);
            Ok(())
        }
    }
}

fn print_uses(key: &SecretKey, passphrase: Option<&str>) {
    let phrase = passphrase.unwrap_or("<passphrase>");
    println!("  MAVProxy:  signing key {phrase}");
    println!(
        "  pymavlink: master.setup_signing(bytes.fromhex(\"{}\"), sign_outgoing=True)",
        key.to_hex()
    );
}

/// `--file`, else the config's `[operator] signing_key` (if the config reads), else the
/// default.
fn key_path(file: Option<PathBuf>, config: &Path) -> PathBuf {
    file.or_else(|| {
        Config::load(config)
            .ok()
            .and_then(|c| c.operator.signing_key)
    })
    .unwrap_or_else(|| PathBuf::from(DEFAULT_KEY))
}

/// A passphrase of [`PASSPHRASE_LEN`] characters from the operating system's generator.
fn random_passphrase() -> std::io::Result<String> {
    let mut bytes = [0u8; PASSPHRASE_LEN];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes
        .iter()
        .map(|b| char::from(ALPHABET[usize::from(b & 31)]))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_generated_key_is_the_passphrase_key_and_shows_back() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("mavlink.key");
        let none = dir.path().join("no.toml");
        let generate = |passphrase: Option<&str>, force| {
            run(KeysCommand::Gen {
                passphrase: passphrase.map(str::to_owned),
                file: Some(file.clone()),
                force,
                config: none.clone(),
            })
        };
        let spaced = generate(Some("field day"), false).unwrap_err();
        assert!(spaced.contains("one word"), "{spaced}");
        generate(Some("field-day"), false).unwrap();
        assert_eq!(
            key_file::load(&file).unwrap(),
            SecretKey::from_passphrase("field-day")
        );
        assert!(generate(None, false).unwrap_err().contains("--force"));
        generate(None, true).unwrap();
        assert_ne!(
            key_file::load(&file).unwrap(),
            SecretKey::from_passphrase("field-day")
        );
        run(KeysCommand::Show {
            file: Some(file.clone()),
            config: none,
        })
        .unwrap();
        let phrase = random_passphrase().unwrap();
        assert_eq!(phrase.len(), PASSPHRASE_LEN);
        assert!(phrase.bytes().all(|c| ALPHABET.contains(&c)));
    }
}
